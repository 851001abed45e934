"""Traffic-impact reports from run folders: data, tables, figures, the HTML/markdown document."""

from dcpp_sumo.report import data, document, figures, tables

__all__ = ["data", "document", "figures", "tables"]
