"""The base every layer may import: seed streams and the protocol's seeds, schedule names,
training budgets, failure tags, JSON I/O, interval statistics and the wire format. It imports
nothing else of tfp-bench."""
