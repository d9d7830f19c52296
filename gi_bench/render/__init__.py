"""Scene -> Mitsuba 3: backend, scene conversion, query-point estimator, views."""
