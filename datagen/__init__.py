"""sunlit."""
