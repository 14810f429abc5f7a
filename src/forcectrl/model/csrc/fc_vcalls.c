/* forcectrl: vector libm calls in a single run (forcectrl.model.vcalls). Put before the
   generated functions. With FC_LIBMVEC (the build links glibc's libmvec) on a target with
   AVX2 (-march=native on such a CPU), a straight-line body's independent sin, cos and tanh
   calls go four to a call of libmvec's AVX2 variants; elsewhere the body is CasADi's. */
#if defined(FC_LIBMVEC) && defined(__AVX2__)
#define FC_VCALLS 1
typedef double fc_vd4 __attribute__((vector_size(4 * sizeof(double))));
fc_vd4 _ZGVdN4v_sin(fc_vd4);
fc_vd4 _ZGVdN4v_cos(fc_vd4);
fc_vd4 _ZGVdN4v_tanh(fc_vd4);
#else
#define FC_VCALLS 0
#endif
/* 1 where the bodies call libmvec (a run then equals a sweep's lanes built on libmvec bit
   for bit), 0 where they call the scalar libm */
int fc_vcalls_libmvec(void) { return FC_VCALLS; }
