"""The leaderboard: results-file schema checks, submission and rendering, the robustness
view, comparison tables, and replay verification of entries."""
