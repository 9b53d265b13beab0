"""Stage 0, the spec: units, parsing and validation (one-line errors naming the field and the fix), and the boost design formulas the parser derives defaults from."""
