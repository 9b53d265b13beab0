"""The embedded timing and memory audit of the generated functions, priced by a target's cost model."""
