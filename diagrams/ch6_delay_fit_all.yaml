# Chapter 6 with the gains fitted to ALL FOUR rows of Table 6-1 at once (issue 26):
#   fmuloop sweep diagrams/ch6_delay_fit_all.yaml diagrams/ch6_table6_1.yaml   # the fitted table
#   fmuloop sweep diagrams/ch6_delay_fit_all.yaml diagrams/ch6_table6_2.yaml   # Table 6-2 predicted
#   python studies/ch6_delay_margin.py                                         # what limits it
# Everything but the gains is ch6_delay.yaml's (which keeps the gains fitted to the 2 sin(t/10)
# + 10 ms row alone, ch6_tune.yaml). These gains come from
#   fmuloop tune diagrams/ch6_delay.yaml diagrams/ch6_tune_all.yaml --backend compiled --workers 2 --out results/ch6-tune-all
# whose scenarios are the four delays of ch6_table6_1.yaml and whose objective is the sum over
# the rows of each row's RMS relative distance of its four cells to the paper's: 936
# evaluations (3744 runs of 10-30 s; differential evolution 320, Nelder-Mead 240, a second
# differential evolution of 256 with a population twice as large, Nelder-Mead 120; 47 min of
# wall time on 2 loaded cores). Best objective 1.4006 at evaluation 930, against 1.417 for the
# one-row gains: no gains in the box give the paper's trend, and the best all-rows fit is a
# small move from the one-row gains (alpha2 up 8 %, Gamma down ~15x: the network's adaptation
# barely matters). Values rounded to 4 digits:
#   k = [272.0, 23.84], alpha = [5.853, 16.33], Gamma_w = 0.03366, Gamma_v = 0.05724,
#   L = 12 neurons, run length 20 s.
# Why no gains reach the trend: see docs/studies.md and studies/ch6_delay_margin.py (the
# delay margin and the errors at small delays are both set by alpha).
extends: ch6_delay.yaml
blocks:
  filter: {type: ofb_filter, params: {k: [272.0, 23.84], alpha: [5.853, 16.33]}}
  dnn:
    type: delay_dnn_observer
    params:
      B: inv([[3.5, 0.2], [0.2, 0.2]])
      k: [272.0, 23.84]
      alpha: [5.853, 16.33]
      L: 12
      gamma_w: 0.03366
      gamma_v: 0.05724
      w_init: [-1, 1]
      proj_bound: 10
  ctrl:
    type: predictor_pd_controller
    params: {B: "inv([[3.5, 0.2], [0.2, 0.2]])", k: [272.0, 23.84], alpha: [5.853, 16.33]}
