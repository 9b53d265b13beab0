"""pecgen's Jinja2 templates, shipped as package data (``pecgen_templates``)."""
