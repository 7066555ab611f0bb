"""trajplan-client: REST and gRPC clients of a trajplan server, blocking and asyncio, with typed requests and
responses (`trajplan_client.models`), the contract's errors as exceptions (`trajplan_client.errors`) and retries
of 503 / UNAVAILABLE, and of RESOURCE_EXHAUSTED the server marked overloaded, that wait the server's Retry-After
(`trajplan_client.retry`).

It depends on httpx, grpcio, protobuf, numpy and scipy only; it never imports the server package `trajplan`.
"""

from trajplan_client.errors import (
    BodyTooLarge,
    DeadlineExceeded,
    Infeasible,
    InternalError,
    InvalidArgument,
    Overloaded,
    RetryableError,
    TrajplanClientError,
    Unavailable,
)
from trajplan_client.grpc import AsyncGrpcClient, GrpcClient
from trajplan_client.models import (
    FrontPoint,
    JointState,
    JointTrajectory,
    LimitOverrides,
    PlanFrontRequest,
    PlanFrontResponse,
    PlanRequest,
    PlanResponse,
    Pose,
    Robot,
    RobotLimits,
    Samples,
    TrajectoryPoint,
)
from trajplan_client.rest import AsyncRestClient, RestClient
from trajplan_client.retry import RetryPolicy

__version__ = "0.1.0"

__all__ = [
    "AsyncGrpcClient", "AsyncRestClient", "BodyTooLarge", "DeadlineExceeded", "FrontPoint", "GrpcClient",
    "Infeasible", "InternalError", "InvalidArgument", "JointState", "JointTrajectory", "LimitOverrides",
    "Overloaded", "PlanFrontRequest", "PlanFrontResponse", "PlanRequest", "PlanResponse", "Pose", "RestClient",
    "RetryPolicy", "RetryableError", "Robot", "RobotLimits", "Samples", "TrajectoryPoint", "TrajplanClientError",
    "Unavailable",
]
