"""Design-level commands over a whole compiled spec: the design rules (pecgen check) and the design of a new spec from ratings (pecgen new)."""
