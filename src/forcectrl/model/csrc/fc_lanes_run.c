/* forcectrl: a lanes run (forcectrl.closedloop.runs.LanesRun): FC_LANES runs of one compiled
   structure, sample after sample, through the lanes kernel FC_LANES_STEP of the closed-loop
   step (forcectrl.model.lanes). Put after the step's C, fc_lanes.c and the kernel, with
   FC_NS, FC_NP and FC_NLOG (the step's state, parameter and log sizes) defined. */
/* s0: LANES x ns (run after run); P: sample k of lane l at P + l * p_lane + k * p_step
   (p_step 0: one column for every sample); S: LANES x ns, the final states; L: LANES x
   nlog x total, each run's signals one after the other, samples k0 ... k0 + steps - 1
   written. */
FC_LANES_TARGET int fc_lanes_run(const double* s0, const double* P, long long p_lane,
                                 long long p_step, double* S, double* L, long long total,
                                 long long k0, long long steps) {
  double s[FC_NS * FC_LANES], sn[FC_NS * FC_LANES], p[FC_NP * FC_LANES];
  double log[FC_NLOG * FC_LANES];
  const double* in[2] = {s, p};
  double* out[2] = {sn, log};
  for (int l = 0; l < FC_LANES; ++l)
    for (int i = 0; i < FC_NS; ++i) s[i * FC_LANES + l] = s0[l * FC_NS + i];
  for (long long k = 0; k < steps; ++k) {
    if (k == 0 || p_step)
      for (int l = 0; l < FC_LANES; ++l)
        for (int i = 0; i < FC_NP; ++i) p[i * FC_LANES + l] = P[l * p_lane + k * p_step + i];
    FC_LANES_STEP(in, out);
    for (int l = 0; l < FC_LANES; ++l)
      for (int j = 0; j < FC_NLOG; ++j)
        L[(l * FC_NLOG + j) * total + k0 + k] = log[j * FC_LANES + l];
    memcpy(s, sn, sizeof s);
  }
  for (int l = 0; l < FC_LANES; ++l)
    for (int i = 0; i < FC_NS; ++i) S[l * FC_NS + i] = s[i * FC_LANES + l];
  return 0;
}
void fc_lanes_sizes(long long* out) { out[0] = FC_NS; out[1] = FC_NP; out[2] = FC_NLOG; }
#ifdef FC_LIBMVEC
int fc_lanes_libmvec(void) { return 1; }
#else
int fc_lanes_libmvec(void) { return 0; }
#endif
