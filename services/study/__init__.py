"""The study as a research instrument: the dataset format, the paper's metrics (state proportions, survey
descriptives, estimator comparison), figures, reports and `asa analyze`."""
