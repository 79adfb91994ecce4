"""Services around the library: progress display and other non-physics helpers."""
