"""Open-loop load generator for trajplan (REST and gRPC): `python -m loadtest --help`."""
