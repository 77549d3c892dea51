# reconstruction/: filled by the reconstruction issue.
