"""What a flight leaves behind: the run folder (layout declared once), summary, offline analysis, Rerun recording, compare and figures."""
