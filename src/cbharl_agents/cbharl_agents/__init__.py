"""Per-robot reinforcement learners of the CB-HAQL reproduction."""
