# bearing-twin calibrate /tmp/cal/bag10 --fit km,um,kinf,mu_c
# RMS cage speed residual 5.626 rad/s before, 1.22 rad/s after, 453 samples
preset: '6304'
traction:
  km: 0.10800823405590375
  um: 0.9995040463892872
  kinf: 0.02606561855804232
mu_c: 0.08007451797029833
