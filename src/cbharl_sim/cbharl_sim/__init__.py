"""Robot soccer simulator of the CB-HAQL reproduction."""
