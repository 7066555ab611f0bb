"""The service's one Settings object: environment variables `TRAJPLAN_*`, overridden by command-line flags,
validated at start so an unsafe value stops the service before it serves anything."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from trajplan.core.robot import DEFAULT_ROBOT, RobotRegistry

MIB = 1024 * 1024
# From how many waypoints "auto" takes the shipped model's start: where v7's was measured faster than the
# heuristic's through the service (`python bench/service_warm_start.py`: 0.87-0.96x at 12-20, 1.07-1.22x at 28-36,
# 1.06-1.48x at 48-128 waypoints, inference included; v6's, v5's, v4's and v3's the same way; README "Learned warm
# start")
AUTO_MODEL_MIN_WAYPOINTS = 28


def default_workers() -> int:
    """SQP worker processes when none is configured: the cores this process may use, at least 2, at most 4.

    At least 2 so that one long plan never holds every worker (with `long_plan_waypoints` at most workers - 1 run
    long plans; on one core the OS time-shares the two). At most 4: each worker holds its own solvers and costs
    its own memory, and one event loop (HTTP, gRPC, the model) feeds them all, so more workers than that add
    memory before they add throughput on the small replicas this service is sized for.
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity call (macOS)
        cores = os.cpu_count() or 1
    return max(2, min(cores, 4))


class Settings(BaseSettings):
    """Service settings. Times in the unit their name says; sizes in bytes or requests."""

    model_config = SettingsConfigDict(env_prefix="TRAJPLAN_", extra="forbid", validate_default=True)

    host: str = Field(default="127.0.0.1", description="address both servers bind")
    http_port: int = Field(default=8000, ge=0, le=65535, description="REST port; 0 picks a free one")
    grpc_port: int = Field(default=50051, ge=0, le=65535, description="gRPC port; 0 picks a free one")

    workers: int = Field(
        default_factory=default_workers, ge=1, le=64,
        description="SQP worker processes; default: the usable cores, at least 2, at most 4 (default_workers)",
    )
    worker_max_rss_mb: float = Field(
        default=2048.0, ge=0, description="a worker whose RSS exceeds this after a job is replaced [MiB]; 0: never"
    )
    long_plan_waypoints: int = Field(
        default=32, ge=2, description="plans with more waypoints are long: at most workers - 1 run at once"
    )
    worker_start_timeout_s: float = Field(default=120.0, gt=0, description="time a worker has to get ready")
    abandon_grace_ms: float = Field(
        default=1000.0, ge=0, description="a plan still running this long past its deadline has its worker killed"
    )
    torch_threads: int = Field(default=1, ge=1, le=64, description="threads of the model's forward pass")

    max_batch_size: int = Field(
        default=32, ge=1, le=1024, description="plans per model forward pass; also the most weights of one front"
    )
    # 0: a batch is cut as soon as the model is free, so a lone request does not wait and requests that arrive
    # during a forward pass form the next batch (through the service, sequential model-start plans 1.2-1.4x
    # faster than with 3 ms: `bench/service_warm_start.py`, bench/RESULTS.md session 9)
    max_wait_ms: float = Field(default=0.0, ge=0, le=1000, description="longest wait to fill a batch")
    queue_size: int = Field(default=256, ge=1, le=100_000, description="plans admitted at once (front: 1 per weight)")
    retry_after_s: float = Field(default=1.0, gt=0, le=3600, description="Retry-After of an overload 503")

    default_timeout_ms: float = Field(default=10_000.0, gt=0, le=600_000, description="deadline if none is given")
    max_body_bytes: int = Field(default=4 * MIB, ge=1024, le=256 * MIB, description="largest REST body")
    grace_period_s: float = Field(default=20.0, ge=0, le=600, description="time in-flight requests get on stop")

    # Request bounds (issue 11): each refusal is 422 / INVALID_ARGUMENT naming the field and the bound.
    max_timeout_ms: float = Field(default=60_000.0, gt=0, le=3_600_000, description="largest timeout_ms accepted")
    max_waypoints: int = Field(default=1000, ge=2, le=100_000, description="most waypoints in one request")
    max_samples: int = Field(  # the defaults are core.problem's DEFAULT_MAX_WAYPOINTS and DEFAULT_MAX_SAMPLES
        default=2_000_000, ge=1000, le=100_000_000,
        description="most sample values (duration × sample_rate_hz × joints) in one response",
    )
    robots_dir: Path | None = Field(
        default=None, description="an operator's folder of robot profiles (<name>/profile.json) beside the shipped ones"
    )
    default_robot: str = Field(
        default=DEFAULT_ROBOT,
        description="the robot a request plans for when it names none, and whose model the model store gives; a "
        "shipped profile or one of robots_dir",
    )

    # HTTP connection hygiene (uvicorn, h11): a request's head and body must arrive within these times.
    http_header_timeout_s: float = Field(
        default=10.0, gt=0, le=600, description="time from connection (or a request's first byte) to its full head"
    )
    http_body_timeout_s: float = Field(
        default=30.0, gt=0, le=3600, description="time from a request's head to the end of its body"
    )
    http_keep_alive_s: int = Field(
        default=5, ge=1, le=3600, description="idle time before a keep-alive connection closes"
    )
    http_max_connections: int = Field(
        default=1000, ge=1, le=100_000, description="open HTTP connections; one more is refused (503) and closed"
    )
    http_max_header_bytes: int = Field(
        default=16 * 1024, ge=1024, le=MIB, description="largest request head (h11's max incomplete event size)"
    )

    warm_start_model: bool = Field(
        default=True, description="load the learned warm start (false: always the heuristic start)"
    )
    auto_model_min_waypoints: int = Field(
        default=AUTO_MODEL_MIN_WAYPOINTS, ge=0, le=1_000_000,
        description="`warm_start` \"auto\" (or omitted) starts from the loaded model's prediction for paths of at "
        "least this many waypoints that the model serves, else from the heuristic; 0: always the heuristic",
    )
    model_dir: Path | None = Field(
        default=None,
        description="a model store (model_store/, its robot's DEFAULT version is loaded) or one model version's "
        "folder; unset: the store installed with the package (trajplan/model_store) when it holds a default "
        "model, else none",
    )

    @field_validator("model_dir")
    @classmethod
    def _model_dir_exists(cls, value: Path | None) -> Path | None:
        if value is not None and not value.is_dir():
            raise ValueError(f"model_dir {str(value)!r} is not a folder")
        return value

    @field_validator("robots_dir")
    @classmethod
    def _robots_dir_exists(cls, value: Path | None) -> Path | None:
        if value is not None and not value.is_dir():
            raise ValueError(f"robots_dir {str(value)!r} is not a folder")
        return value

    @field_validator("default_robot")
    @classmethod
    def _default_robot_known(cls, value: str, info: ValidationInfo) -> str:
        """A profile of the registry the service will scan (the shipped ones and robots_dir)."""
        robots_dir = info.data.get("robots_dir")
        names = RobotRegistry.scan(*([robots_dir] if robots_dir is not None else [])).names
        if value not in names:
            raise ValueError(f"default_robot {value!r} is no robot profile; known: {', '.join(names)}")
        return value

    @model_validator(mode="after")
    def _default_timeout_within_max(self) -> Settings:
        if self.default_timeout_ms > self.max_timeout_ms:
            raise ValueError(
                f"default_timeout_ms {self.default_timeout_ms:g} is over max_timeout_ms {self.max_timeout_ms:g}"
            )
        return self

    @model_validator(mode="after")
    def _ports_differ(self) -> Settings:
        if self.http_port and self.http_port == self.grpc_port:
            raise ValueError(f"http_port and grpc_port are both {self.http_port}")
        return self

    @classmethod
    def load(cls, **overrides: Any) -> Settings:
        """Settings from the environment with `overrides` (command-line flags) on top; None means not given."""
        return cls(**{k: v for k, v in overrides.items() if v is not None})


def setting_errors(error: ValidationError) -> list[str]:
    """One line per refused setting, naming it: "invalid setting model_dir: ...", for the commands to print."""
    return [f"invalid setting {'.'.join(str(p) for p in e['loc']) or 'settings'}: {e['msg']}" for e in error.errors()]
