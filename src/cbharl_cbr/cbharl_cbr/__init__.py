"""Case-based reasoning of the CB-HAQL reproduction: cases, retrieval, adaptation."""
