"""The tuning dashboard: state (param) and layout (Panel)."""
