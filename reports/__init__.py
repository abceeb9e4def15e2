"""The report template (``report.typ``); ``flexcontrol report`` writes its PDFs here by default."""
