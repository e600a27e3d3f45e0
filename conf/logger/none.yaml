# No logger backend: metrics.jsonl is still written.
