# bearing-twin calibrate /tmp/cal/bag10 --fit km,um,kinf,mu_c
# RMS cage speed residual 5.626 rad/s before, 1.22 rad/s after, 453 samples
preset: '6304'
traction:
  km: 0.10800778683508501
  um: 0.999506334424913
  kinf: 0.02606509586241977
mu_c: 0.0800746037602554
