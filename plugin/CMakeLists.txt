# plugin/: filled by the COLMAP database issue.
