"""Rendering of study results into Markdown and HTML reports (reads results, never solves)."""
