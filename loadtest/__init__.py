"""Open-loop load generator for trajplan (REST and gRPC): `trajplan loadtest --help`, or `python -m loadtest`."""
