/*
 * Single-precision sin, cos, exp and tanh for the float export, in plain IEEE float
 * arithmetic (no libm calls, no double), so that every target computes bit-identical
 * results: the torques of eq. (8) are sensitive enough to q (kP B J^-1 J ~ 1e5 N m/rad)
 * that a one-ulp difference between two C libraries' sinf shows up at 1e-5 in u.
 *
 * sin/cos: Cody-Waite reduction by pi/2 (three-part constant), Taylor polynomials to
 * degree 13/14 on [-pi/4, pi/4]; error about 1 ulp for |x| up to 1e4.
 * exp: reduction by ln 2 (two-part constant), Taylor polynomial to degree 8, scaling by
 * the exponent bits. tanh: odd Taylor series for |x| < 0.5, 1 - 2 / (exp(2|x|) + 1) above,
 * +-1 beyond |x| = 9.1 (absolute error below 2e-7 everywhere).
 */
#ifndef FC_MATH_H
#define FC_MATH_H

#include <stdint.h>
#include <string.h>

static inline float fc_sin_poly(float r)
{
    float z = r * r;
    return r + r * z * (-1.66666672e-01f + z * (8.33333377e-03f + z * (-1.98412701e-04f
        + z * (2.75573188e-06f + z * (-2.50521079e-08f + z * 1.60590444e-10f)))));
}

static inline float fc_cos_poly(float r)
{
    float z = r * r;
    return 1.0f - 0.5f * z + z * z * (4.16666679e-02f + z * (-1.38888892e-03f
        + z * (2.48015876e-05f + z * (-2.75573200e-07f + z * (2.08767559e-09f
        + z * -1.14707454e-11f)))));
}

/* x = k pi/2 + r, |r| <= pi/4 (approximately); returns k and sets *r */
static inline int fc_reduce_half_pi(float x, float *r)
{
    float k = x * 6.36619747e-01f;
    int n = (int)(k >= 0.0f ? k + 0.5f : k - 0.5f);
    float kn = (float)n;
    /* pi/2 = 1.5703125 + 4.837512969970703125e-4 + 7.54979013e-8: the first two have few
     * significant bits, so kn times them is exact for |kn| < 2^11 */
    *r = ((x - kn * 1.5703125f) - kn * 4.837512969970703125e-4f) - kn * 7.54979013e-08f;
    return n;
}

static inline float fc_sinf(float x)
{
    float r;
    int n = fc_reduce_half_pi(x, &r) & 3;
    return n == 0 ? fc_sin_poly(r) : n == 1 ? fc_cos_poly(r)
         : n == 2 ? -fc_sin_poly(r) : -fc_cos_poly(r);
}

static inline float fc_cosf(float x)
{
    float r;
    int n = fc_reduce_half_pi(x, &r) & 3;
    return n == 0 ? fc_cos_poly(r) : n == 1 ? -fc_sin_poly(r)
         : n == 2 ? -fc_cos_poly(r) : fc_sin_poly(r);
}

/* exp(x) for -87 < x < 88 */
static inline float fc_expf(float x)
{
    float k = x * 1.44269502e+00f;
    int n = (int)(k >= 0.0f ? k + 0.5f : k - 0.5f);
    float kn = (float)n;
    float r = (x - kn * 6.93145752e-01f) - kn * 1.42860677e-06f;
    float p = 1.0f + r * (1.0f + r * (0.5f + r * (1.66666672e-01f + r * (4.16666679e-02f
        + r * (8.33333377e-03f + r * (1.38888892e-03f + r * (1.98412701e-04f
        + r * 2.48015876e-05f)))))));
    uint32_t bits = (uint32_t)(n + 127) << 23;
    float scale;
    memcpy(&scale, &bits, sizeof scale);
    return p * scale;
}

static inline float fc_tanhf(float x)
{
    float a = x < 0.0f ? -x : x;
    float t;
    if (a < 0.5f) {
        float z = a * a;
        t = a + a * z * (-3.33333343e-01f + z * (1.33333340e-01f + z * (-5.39682545e-02f
            + z * (2.18694881e-02f + z * (-8.86323582e-03f + z * (3.59212793e-03f
            + z * (-1.45583437e-03f + z * 5.90027426e-04f)))))));
    } else if (a < 9.1f) {
        t = 1.0f - 2.0f / (fc_expf(2.0f * a) + 1.0f);
    } else {
        t = 1.0f;
    }
    return x < 0.0f ? -t : t;
}

#endif /* FC_MATH_H */
