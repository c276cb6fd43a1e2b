"""Figure reproductions: one module per figure family (HELP, add_arguments, run)."""
