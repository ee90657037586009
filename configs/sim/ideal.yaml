# The truth simulator with every effect off: it then follows the analytic model exactly.
ideal: true
