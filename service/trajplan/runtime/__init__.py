"""Runtime: turning requests into plans within a process (local), the micro-batcher and the SQP worker pool."""
