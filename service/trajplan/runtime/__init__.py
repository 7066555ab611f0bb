"""Runtime: the micro-batcher, the SQP worker pool, model loading and the planning service the adapters call."""
