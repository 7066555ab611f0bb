"""Generated gRPC stubs of proto/trajplan/v1/planner.proto: python -m trajplan.api.proto_gen."""
