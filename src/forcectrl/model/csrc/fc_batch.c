/* forcectrl: run a generated CasADi function over N samples on dense numpy memory.

   Appended to a model's generated C (one translation unit, built as ISO C99 by
   forcectrl.model.loader), after the lanes helpers (fc_lanes.c) and followed by the lanes
   kernels of forcectrl.model.lanes. */
#include <math.h>
#include <string.h>

#define FC_MAX_IO 16
typedef int (*fc_casadi_fn)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*,
                            int);
typedef struct {
  void* f;                          /* the generated function */
  long long n_in, n_out;
  const double* arg[FC_MAX_IO];     /* sample 0 of each input */
  long long in_size[FC_MAX_IO];     /* entries of one sample */
  long long in_stride[FC_MAX_IO];   /* doubles from one sample to the next (0: broadcast) */
  double* res[FC_MAX_IO];           /* sample 0 of each dense output */
  long long nnz[FC_MAX_IO];         /* structural non-zeros of each output */
  long long numel[FC_MAX_IO];       /* dense entries of one output sample */
  const long long* dst[FC_MAX_IO];  /* position of each non-zero in the dense sample, or
                                       NULL: the non-zeros are the dense sample */
  casadi_int* iw;
  double* w;
  double* nz;                       /* room for the non-zeros of every output */
  long long bad_arg;                /* set with a non-finite input */
  void* lanes;                      /* the function's lanes kernel, or NULL */
  double* lanebuf;                  /* FC_LANES x (every input + every output's nnz) */
} fc_plan;

/* 0 when every input of the n samples is finite; else 1 + the first sample with a
   non-finite input (its argument in bad_arg). Run before a batch writes anything. */
long long fc_check(fc_plan* p, long long n) {
  for (long long s = 0; s < n; ++s) {
    for (long long i = 0; i < p->n_in; ++i) {
      const double* a = p->arg[i] + s * p->in_stride[i];
      for (long long k = 0; k < p->in_size[i]; ++k) {
        if (!isfinite(a[k])) { p->bad_arg = i; return s + 1; }
      }
    }
  }
  return 0;
}

/* The n samples FC_LANES at a time through the lanes kernel: gather each input into lane
   order (a last block short of FC_LANES repeats its last sample; a non-finite entry stops
   the run as fc_run's check does, the samples before it written), compute, scatter the
   outputs of the samples that exist. */
static long long fc_run_lanes(fc_plan* p, long long n) {
  fc_lanes_fn kernel = (fc_lanes_fn)p->lanes;
  double* in[FC_MAX_IO];
  double* out[FC_MAX_IO];
  double* b = p->lanebuf;
  for (long long i = 0; i < p->n_in; ++i) { in[i] = b; b += p->in_size[i] * FC_LANES; }
  for (long long j = 0; j < p->n_out; ++j) { out[j] = b; b += p->nnz[j] * FC_LANES; }
  for (long long s0 = 0; s0 < n; s0 += FC_LANES) {
    long long m = n - s0 < FC_LANES ? n - s0 : FC_LANES;
    for (long long i = 0; i < p->n_in; ++i) {
      for (long long l = 0; l < FC_LANES; ++l) {
        const double* a = p->arg[i] + (s0 + (l < m ? l : m - 1)) * p->in_stride[i];
        for (long long k = 0; k < p->in_size[i]; ++k) {
          if (!isfinite(a[k])) { p->bad_arg = i; return s0 + (l < m ? l : m - 1) + 1; }
          in[i][k * FC_LANES + l] = a[k];
        }
      }
    }
    kernel((const double* const*)in, out);
    for (long long j = 0; j < p->n_out; ++j) {
      for (long long l = 0; l < m; ++l) {
        double* o = p->res[j] + (s0 + l) * p->numel[j];
        const double* v = out[j] + l;
        if (p->dst[j]) {
          memset(o, 0, (size_t)p->numel[j] * sizeof(double));
          for (long long k = 0; k < p->nnz[j]; ++k) o[p->dst[j][k]] = v[k * FC_LANES];
        } else {
          for (long long k = 0; k < p->nnz[j]; ++k) o[k] = v[k * FC_LANES];
        }
      }
    }
  }
  return 0;
}

/* 0 when done; 1 + the sample index of a non-finite input (its argument in bad_arg);
   -1 when the function reports an error. With a lanes kernel and n >= FC_LANES the
   samples go through it. */
long long fc_run(fc_plan* p, long long n) {
  if (p->lanes && n >= FC_LANES) return fc_run_lanes(p, n);
  const casadi_real* argv[FC_MAX_IO];
  casadi_real* resv[FC_MAX_IO];
  fc_casadi_fn f = (fc_casadi_fn)p->f;
  for (long long s = 0; s < n; ++s) {
    for (long long i = 0; i < p->n_in; ++i) {
      const double* a = p->arg[i] + s * p->in_stride[i];
      for (long long k = 0; k < p->in_size[i]; ++k) {
        if (!isfinite(a[k])) { p->bad_arg = i; return s + 1; }
      }
      argv[i] = a;
    }
    double* nz = p->nz;
    for (long long j = 0; j < p->n_out; ++j) {
      if (p->dst[j]) { resv[j] = nz; nz += p->nnz[j]; }
      else resv[j] = p->res[j] + s * p->numel[j];
    }
    if (f(argv, resv, p->iw, p->w, 0)) return -1;
    for (long long j = 0; j < p->n_out; ++j) {
      if (!p->dst[j]) continue;
      double* o = p->res[j] + s * p->numel[j];
      memset(o, 0, (size_t)p->numel[j] * sizeof(double));
      for (long long k = 0; k < p->nnz[j]; ++k) o[p->dst[j][k]] = resv[j][k];
    }
  }
  return 0;
}
