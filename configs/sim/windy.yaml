# The realistic vehicle in gusty air, seen by a slower, laggier mocap with dropouts.
truth:
  wind: true
  wind_gust_sigma_n: 0.01
mocap:
  rate_hz: 100
  latency_ms: 12
  jitter_ms: 2
  dropout_probability: 0.002
