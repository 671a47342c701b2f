"""File writers shared by commands (solution CSV, .pos)."""
