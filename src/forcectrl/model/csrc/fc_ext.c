/* forcectrl: the CPython extension behind a single direct model call (forcectrl.model.calls):
   reads float64 numpy arrays in place, refuses a non-finite entry, calls the generated C and
   returns new arrays. Compiled once per Python and numpy into the compiled cache (ext/). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define FCX_MAX 16
#define FCX_STACK 4096
typedef int (*fcx_fn)(const double**, double**, long long*, double*, int);

typedef struct {
  PyObject_HEAD
  fcx_fn f;
  int n_in, n_out;
  Py_ssize_t in_size[FCX_MAX];
  int nd[FCX_MAX];
  npy_intp dims[FCX_MAX][2];
  Py_ssize_t nnz[FCX_MAX], numel[FCX_MAX];
  long long* dst[FCX_MAX];
  Py_ssize_t sz_iw, sz_w, sz_nz;
  PyObject* errors[FCX_MAX];
  PyObject* fail;
} Caller;

static void Caller_dealloc(Caller* self) {
  for (int i = 0; i < FCX_MAX; ++i) { free(self->dst[i]); Py_XDECREF(self->errors[i]); }
  Py_XDECREF(self->fail);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

/* Caller(address, in_sizes, out_dims, dst, sz_iw, sz_w, errors, fail) */
static int Caller_init(Caller* self, PyObject* args, PyObject* kw) {
  (void)kw; /* positional arguments only */
  unsigned long long addr;
  PyObject *ins, *outs, *dsts, *errs, *fail;
  Py_ssize_t iw, w;
  if (!PyArg_ParseTuple(args, "KO!O!O!nnO!U", &addr, &PyTuple_Type, &ins, &PyTuple_Type,
                        &outs, &PyTuple_Type, &dsts, &iw, &w, &PyTuple_Type, &errs, &fail))
    return -1;
  Py_ssize_t ni = PyTuple_GET_SIZE(ins), no = PyTuple_GET_SIZE(outs);
  if (ni > FCX_MAX || no > FCX_MAX || PyTuple_GET_SIZE(dsts) != no ||
      PyTuple_GET_SIZE(errs) != ni) {
    PyErr_SetString(PyExc_ValueError, "bad Caller layout");
    return -1;
  }
  self->f = (fcx_fn)(uintptr_t)addr;
  self->n_in = (int)ni; self->n_out = (int)no;
  self->sz_iw = iw; self->sz_w = w; self->sz_nz = 0;
  for (Py_ssize_t i = 0; i < ni; ++i) {
    self->in_size[i] = PyLong_AsSsize_t(PyTuple_GET_ITEM(ins, i));
    self->errors[i] = PyTuple_GET_ITEM(errs, i); Py_INCREF(self->errors[i]);
  }
  for (Py_ssize_t j = 0; j < no; ++j) {
    PyObject* d = PyTuple_GET_ITEM(outs, j);
    PyObject* m = PyTuple_GET_ITEM(dsts, j);
    self->nd[j] = (int)PyTuple_GET_SIZE(d);
    self->numel[j] = 1;
    for (int k = 0; k < self->nd[j]; ++k) {
      self->dims[j][k] = PyLong_AsSsize_t(PyTuple_GET_ITEM(d, k));
      self->numel[j] *= self->dims[j][k];
    }
    if (m == Py_None) { self->dst[j] = NULL; self->nnz[j] = self->numel[j]; continue; }
    Py_ssize_t bytes = PyBytes_GET_SIZE(m);
    self->nnz[j] = bytes / (Py_ssize_t)sizeof(long long);
    self->dst[j] = (long long*)malloc(bytes > 0 ? (size_t)bytes : 1);
    if (!self->dst[j]) { PyErr_NoMemory(); return -1; }
    memcpy(self->dst[j], PyBytes_AS_STRING(m), (size_t)bytes);
    self->sz_nz += self->nnz[j];
  }
  self->fail = fail; Py_INCREF(fail);
  return PyErr_Occurred() ? -1 : 0;
}

static PyObject* Caller_call(Caller* self, PyObject* args, PyObject* kw) {
  Py_ssize_t n = PyTuple_GET_SIZE(args);
  if ((kw && PyDict_GET_SIZE(kw)) || n != self->n_in) Py_RETURN_NOTIMPLEMENTED;
  const double* argv[FCX_MAX];
  double* resv[FCX_MAX];
  PyObject* out[FCX_MAX];
  for (Py_ssize_t i = 0; i < n; ++i) {
    PyObject* a = PyTuple_GET_ITEM(args, i);
    if (!PyArray_CheckExact(a)) Py_RETURN_NOTIMPLEMENTED;
    PyArrayObject* arr = (PyArrayObject*)a;
    if (PyArray_TYPE(arr) != NPY_DOUBLE || PyArray_NDIM(arr) != 1 ||
        PyArray_DIM(arr, 0) != self->in_size[i] || !PyArray_ISCARRAY_RO(arr) ||
        !PyArray_ISNOTSWAPPED(arr))
      Py_RETURN_NOTIMPLEMENTED;
    const double* d = (const double*)PyArray_DATA(arr);
    for (Py_ssize_t k = 0; k < self->in_size[i]; ++k) {
      if (!isfinite(d[k])) { PyErr_SetObject(PyExc_ValueError, self->errors[i]); return NULL; }
    }
    argv[i] = d;
  }
  double stack[FCX_STACK];
  long long istack[64];
  Py_ssize_t need = self->sz_w + self->sz_nz;
  double* w = need <= FCX_STACK ? stack : (double*)malloc((size_t)need * sizeof(double));
  long long* iw = self->sz_iw <= 64 ? istack
                  : (long long*)malloc((size_t)self->sz_iw * sizeof(long long));
  if (!w || !iw) {
    if (w && w != stack) free(w);
    if (iw && iw != istack) free(iw);
    return PyErr_NoMemory();
  }
  double* nz = w + self->sz_w;
  int j;
  for (j = 0; j < self->n_out; ++j) {
    out[j] = PyArray_SimpleNew(self->nd[j], self->dims[j], NPY_DOUBLE);
    if (!out[j]) break;
    if (self->dst[j]) { resv[j] = nz; nz += self->nnz[j]; }
    else resv[j] = (double*)PyArray_DATA((PyArrayObject*)out[j]);
  }
  int rc = j < self->n_out ? -2 : self->f(argv, resv, iw, w, 0);
  if (rc == 0) {
    for (j = 0; j < self->n_out; ++j) {
      if (!self->dst[j]) continue;
      double* o = (double*)PyArray_DATA((PyArrayObject*)out[j]);
      memset(o, 0, (size_t)self->numel[j] * sizeof(double));
      for (Py_ssize_t k = 0; k < self->nnz[j]; ++k) o[self->dst[j][k]] = resv[j][k];
    }
  }
  if (w != stack) free(w);
  if (iw != istack) free(iw);
  if (rc != 0) {
    for (int k = 0; k < j && k < self->n_out; ++k) Py_XDECREF(out[k]);
    if (rc == -2) return NULL;
    PyErr_SetObject(PyExc_ValueError, self->fail);
    return NULL;
  }
  if (self->n_out == 1) return out[0];
  PyObject* t = PyTuple_New(self->n_out);
  if (!t) { for (j = 0; j < self->n_out; ++j) Py_DECREF(out[j]); return NULL; }
  for (j = 0; j < self->n_out; ++j) PyTuple_SET_ITEM(t, j, out[j]);
  return t;
}

static PyTypeObject CallerType = {
  PyVarObject_HEAD_INIT(NULL, 0)
  .tp_name = "_fcfast.Caller",
  .tp_basicsize = sizeof(Caller),
  .tp_dealloc = (destructor)Caller_dealloc,
  .tp_call = (ternaryfunc)Caller_call,
  .tp_flags = Py_TPFLAGS_DEFAULT,
  .tp_doc = "A generated CasADi function called on 1-D float64 numpy arrays.",
  .tp_init = (initproc)Caller_init,
  .tp_new = PyType_GenericNew,
};

static struct PyModuleDef fcfast_module = {
  .m_base = PyModuleDef_HEAD_INIT,
  .m_name = "_fcfast",
  .m_doc = "forcectrl's direct model calls",
  .m_size = -1,
};

PyMODINIT_FUNC PyInit__fcfast(void) {
  import_array();
  if (PyType_Ready(&CallerType) < 0) return NULL;
  PyObject* m = PyModule_Create(&fcfast_module);
  if (!m) return NULL;
  Py_INCREF(&CallerType);
  if (PyModule_AddObject(m, "Caller", (PyObject*)&CallerType) < 0) {
    Py_DECREF(&CallerType); Py_DECREF(m); return NULL;
  }
  return m;
}
