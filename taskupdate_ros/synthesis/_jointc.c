/* The compiled kernel of the joint search (taskupdate_ros/synthesis/joint.py, JointSearch.run_python).
 *
 * The same loop as the pure-Python reference, step for step: joint states are codes part * N + s; the
 * queue holds (key = distance + heuristic, code, distance) entries popped in (key, code) order (a radix
 * heap over the keys' IEEE bits, equal keys by code: the order of the reference's heapq), an entry is
 * expanded iff its distance is still the code's; parts (one run-set id per automaton) are interned in
 * the order they are first reached; a part's successor is computed once per letter signature.  What
 * the kernel has not seen yet is asked of Python: run-set moves (step(i, sid, letter) -> -1 for DEAD or
 * 2 * sid2 + visited) with the new set's lower bounds (lb(i, sid) -> N doubles), the candidates of an
 * expanded state whose mask has unresolved targets (settle(code, g, M, sets) -> stop?) and, every 256
 * expanded states, the budget (periodic(key) -> stop?).  Python keeps the bytes `done` (masks with no
 * unresolved target below) and `unres` (unresolved targets) up to date.  Distances and predecessors live
 * in bytearrays handed back to Python.
 *
 * search(N, K, rc, ry, s0, start, start_vis, n_letters, nsig, sig_letters, grp_off, grp_sig, grp_eoff,
 *        e_s2, e_cost, step, settle, periodic, lb, done, unres, budget)
 *   -> (ok, reached, pops, edges, parts, dist, pred)
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#define UNKNOWN (-2)
#define DEAD (-1)

typedef struct {
    double key; /* g + heuristic, the order */
    double g;   /* the distance the entry was queued with */
    int32_t code;
} Entry;

typedef struct Bucket {
    Entry *v;
    int64_t n, cap;
} Bucket;

typedef struct {
    /* inputs */
    int64_t N;
    int K, rc, ry, nsig;
    const int32_t *sig_letters; /* nsig * K */
    const int32_t *n_letters;   /* K */
    const int32_t *grp_off;     /* N + 1 */
    const int32_t *grp_sig;
    const int32_t *grp_eoff;
    const int32_t *e_s2;
    const double *e_cost;
    const uint8_t *done;
    const uint8_t *unres;
    PyObject *step_cb, *settle_cb, *periodic_cb, *lb_cb;
    /* per automaton: run-set moves (rows x n_letters, UNKNOWN until asked) and visited bits */
    int32_t **tab;
    uint8_t **vis;
    double **lb; /* rows x N: lower bound of the cost to a visited run */
    int64_t *rows;
    double *vals; /* ry scratch */
    int *order;   /* ry scratch */
    /* parts */
    int32_t *parts; /* cap_parts * K */
    int32_t *trans; /* cap_parts * nsig */
    int64_t *valid;
    int64_t nparts, cap_parts;
    int64_t *hash; /* open addressing, part ids, -1 empty */
    int64_t hcap;
    /* codes */
    PyObject *dist_obj, *pred_obj; /* bytearrays of double / int32, cap_parts * N entries */
    double *dist;
    int32_t *pred;
    /* priority queue of (distance, code) entries, lazy deletion like the reference's heapq */
    Bucket *buckets; /* 65 */
    uint64_t last;
    int64_t hsize;
    int32_t *scratch; /* K */
    int64_t *next_part; /* per group of one robot state: its successor part */
} JS;

static void js_free(JS *js) {
    if (js->tab) {
        for (int i = 0; i < js->K; i++) {
            PyMem_Free(js->tab[i]);
            PyMem_Free(js->vis[i]);
            PyMem_Free(js->lb[i]);
        }
    }
    PyMem_Free(js->tab);
    PyMem_Free(js->vis);
    PyMem_Free(js->lb);
    PyMem_Free(js->vals);
    PyMem_Free(js->order);
    PyMem_Free(js->rows);
    PyMem_Free(js->parts);
    PyMem_Free(js->trans);
    PyMem_Free(js->valid);
    PyMem_Free(js->hash);
    if (js->buckets)
        for (int i = 0; i < 65; i++) PyMem_Free(js->buckets[i].v);
    PyMem_Free(js->buckets);
    PyMem_Free(js->scratch);
    PyMem_Free(js->next_part);
    Py_XDECREF(js->dist_obj);
    Py_XDECREF(js->pred_obj);
}

static int ensure_rows(JS *js, int i, int64_t sid) {
    if (sid < js->rows[i]) return 0;
    int64_t rows = js->rows[i] ? js->rows[i] : 4;
    while (rows <= sid) rows *= 2;
    int64_t L = js->n_letters[i];
    int32_t *t = PyMem_Realloc(js->tab[i], (size_t)(rows * L) * sizeof(int32_t));
    if (!t) { PyErr_NoMemory(); return -1; }
    for (int64_t k = js->rows[i] * L; k < rows * L; k++) t[k] = UNKNOWN;
    js->tab[i] = t;
    uint8_t *v = PyMem_Realloc(js->vis[i], (size_t)rows);
    if (!v) { PyErr_NoMemory(); return -1; }
    memset(v + js->rows[i], 0, (size_t)(rows - js->rows[i]));
    js->vis[i] = v;
    double *lb = PyMem_Realloc(js->lb[i], (size_t)(rows * js->N) * sizeof(double));
    if (!lb) { PyErr_NoMemory(); return -1; }
    js->lb[i] = lb;
    js->rows[i] = rows;
    return 0;
}

static int learn(JS *js, int i, int32_t sid, int visited);

static uint64_t hash_part(const int32_t *p, int K) {
    uint64_t h = 1469598103934665603ULL;
    for (int i = 0; i < K; i++) {
        h ^= (uint64_t)(uint32_t)p[i];
        h *= 1099511628211ULL;
        h ^= h >> 29;
    }
    return h;
}

static int rehash(JS *js, int64_t cap) {
    int64_t *h = PyMem_Malloc((size_t)cap * sizeof(int64_t));
    if (!h) { PyErr_NoMemory(); return -1; }
    for (int64_t k = 0; k < cap; k++) h[k] = -1;
    for (int64_t p = 0; p < js->nparts; p++) {
        uint64_t k = hash_part(js->parts + p * js->K, js->K) & (uint64_t)(cap - 1);
        while (h[k] >= 0) k = (k + 1) & (uint64_t)(cap - 1);
        h[k] = p;
    }
    PyMem_Free(js->hash);
    js->hash = h;
    js->hcap = cap;
    return 0;
}

static int grow_bytearray(PyObject *obj, Py_ssize_t size) {
    return PyByteArray_Resize(obj, size);
}

static int grow_parts(JS *js) {
    int64_t cap = js->cap_parts ? js->cap_parts * 2 : 64;
    int64_t N = js->N;
    if (cap * N >= INT32_MAX) {
        cap = (INT32_MAX - 1) / N;
        if (cap <= js->cap_parts) {
            PyErr_SetString(PyExc_MemoryError, "joint search: more than 2^31 joint states for the compiled kernel");
            return -1;
        }
    }
    int32_t *parts = PyMem_Realloc(js->parts, (size_t)(cap * js->K) * sizeof(int32_t));
    if (!parts) { PyErr_NoMemory(); return -1; }
    js->parts = parts;
    int32_t *trans = PyMem_Realloc(js->trans, (size_t)(cap * js->nsig) * sizeof(int32_t));
    if (!trans) { PyErr_NoMemory(); return -1; }
    js->trans = trans;
    int64_t *valid = PyMem_Realloc(js->valid, (size_t)cap * sizeof(int64_t));
    if (!valid) { PyErr_NoMemory(); return -1; }
    js->valid = valid;
    if (grow_bytearray(js->dist_obj, (Py_ssize_t)(cap * N) * (Py_ssize_t)sizeof(double)) < 0) return -1;
    if (grow_bytearray(js->pred_obj, (Py_ssize_t)(cap * N) * (Py_ssize_t)sizeof(int32_t)) < 0) return -1;
    js->dist = (double *)PyByteArray_AS_STRING(js->dist_obj);
    js->pred = (int32_t *)PyByteArray_AS_STRING(js->pred_obj);
    js->cap_parts = cap;
    return 0;
}

/* The id of the part js->scratch, interned (a new one gets its distances, valid mask and moves). */
static int64_t intern(JS *js) {
    int K = js->K;
    const int32_t *key = js->scratch;
    uint64_t mask = (uint64_t)(js->hcap - 1);
    uint64_t k = hash_part(key, K) & mask;
    while (js->hash[k] >= 0) {
        int64_t p = js->hash[k];
        if (memcmp(js->parts + p * K, key, (size_t)K * sizeof(int32_t)) == 0) return p;
        k = (k + 1) & mask;
    }
    if (js->nparts == js->cap_parts && grow_parts(js) < 0) return -1;
    int64_t p = js->nparts++;
    memcpy(js->parts + p * K, key, (size_t)K * sizeof(int32_t));
    for (int s = 0; s < js->nsig; s++) js->trans[p * js->nsig + s] = UNKNOWN;
    int64_t m = 0;
    int ok = 1;
    for (int i = 0; i < js->rc; i++)
        if (key[i] == DEAD || !(js->vis[i][key[i]] & 1)) { ok = 0; break; }
    if (ok) {
        for (int l = 0; l < js->ry; l++) {
            int32_t sid = key[js->rc + l];
            if (sid != DEAD && (js->vis[js->rc + l][sid] & 1)) m |= (int64_t)1 << l;
        }
    }
    js->valid[p] = ok ? m : -1;
    int64_t N = js->N;
    for (int64_t c = p * N; c < (p + 1) * N; c++) {
        js->dist[c] = HUGE_VAL;
        js->pred[c] = -1;
    }
    js->hash[k] = p;
    if (2 * js->nparts > js->hcap && rehash(js, js->hcap * 2) < 0) return -1;
    return p;
}

/* Successor part of part p on signature sig: a part id, DEAD (-1: the current task died) or -2 on error. */
static int64_t successor(JS *js, int64_t p, int sig) {
    int K = js->K;
    const int32_t *letters = js->sig_letters + (int64_t)sig * K;
    for (int i = 0; i < K; i++) {
        int32_t sid = js->parts[p * K + i];
        if (sid == DEAD) { js->scratch[i] = DEAD; continue; }
        int32_t letter = letters[i];
        int32_t sid2 = js->tab[i][(int64_t)sid * js->n_letters[i] + letter];
        if (sid2 == UNKNOWN) {
            PyObject *r = PyObject_CallFunction(js->step_cb, "iii", i, (int)sid, (int)letter);
            if (!r) return -2;
            long code = PyLong_AsLong(r);
            Py_DECREF(r);
            if (code == -1 && PyErr_Occurred()) return -2;
            if (code < 0) {
                sid2 = DEAD;
            } else {
                sid2 = (int32_t)(code >> 1);
                if (sid2 >= js->rows[i] || !(js->vis[i][sid2] & 2))
                    if (learn(js, i, sid2, (int)(code & 1)) < 0) return -2;
            }
            js->tab[i][(int64_t)sid * js->n_letters[i] + letter] = sid2;
        }
        if (sid2 == DEAD && i < js->rc) {
            js->trans[p * js->nsig + sig] = DEAD;
            return DEAD;
        }
        js->scratch[i] = sid2;
    }
    int64_t p2 = intern(js);
    if (p2 < 0) return -2;
    js->trans[p * js->nsig + sig] = (int32_t)p2;
    return p2;
}

/* Run set sid of automaton i is new to the kernel: its visited bit and its row of lower bounds. */
static int learn(JS *js, int i, int32_t sid, int visited) {
    if (ensure_rows(js, i, sid) < 0) return -1;
    js->vis[i][sid] = (uint8_t)(visited ? 3 : 2); /* bit 0: visited, bit 1: known */
    PyObject *r = PyObject_CallFunction(js->lb_cb, "ii", i, (int)sid);
    if (!r) return -1;
    Py_buffer b;
    if (PyObject_GetBuffer(r, &b, PyBUF_C_CONTIGUOUS) < 0) { Py_DECREF(r); return -1; }
    int ok = b.len == (Py_ssize_t)(js->N * (int64_t)sizeof(double));
    if (ok) memcpy(js->lb[i] + (int64_t)sid * js->N, b.buf, (size_t)b.len);
    PyBuffer_Release(&b);
    Py_DECREF(r);
    if (!ok) { PyErr_SetString(PyExc_ValueError, "joint kernel: a lower-bound row of the wrong size"); return -1; }
    return 0;
}

/* JointSearch.heuristic: the least over unresolved targets of the largest automaton bound (inf: none). */
static double heuristic(JS *js, int64_t p, int64_t s) {
    const int32_t *sets = js->parts + p * js->K;
    int64_t N = js->N;
    int rc = js->rc, ry = js->ry;
    double hc = 0.0;
    for (int i = 0; i < rc; i++) {
        double v = js->lb[i][(int64_t)sets[i] * N + s];
        if (v > hc) hc = v;
    }
    if (js->unres[0]) return hc;
    double *vals = js->vals;
    int *order = js->order;
    for (int l = 0; l < ry; l++) {
        int32_t sid = sets[rc + l];
        double v = sid == DEAD ? HUGE_VAL : js->lb[rc + l][(int64_t)sid * N + s];
        /* insertion by (value, index), the reference's sort of (value, index) pairs */
        int k = l;
        while (k > 0 && vals[k - 1] > v) {
            vals[k] = vals[k - 1];
            order[k] = order[k - 1];
            k--;
        }
        vals[k] = v;
        order[k] = l;
    }
    int64_t S = 0;
    for (int k = 0; k < ry; k++) {
        double v = vals[k];
        if (v == HUGE_VAL) return HUGE_VAL;
        S |= (int64_t)1 << order[k];
        if (js->unres[S]) return v > hc ? v : hc;
    }
    return HUGE_VAL;
}

/* -- the priority queue: a radix heap of (distance, code) entries ----------------------------------
 * Dijkstra's keys never fall below the last one extracted (costs are non-negative), so entries go to
 * bucket "highest bit in which the key's IEEE pattern differs from the last key" (for non-negative
 * doubles the bit patterns order as the numbers do) and bucket 0 holds the entries equal to the last
 * key, as a binary heap by code: the order is (distance, code), the reference's heapq order. */
static inline uint64_t key_bits(double d) {
    uint64_t k;
    d += 0.0; /* -0.0 -> +0.0 */
    memcpy(&k, &d, sizeof k);
    return k;
}

static int bucket_append(Bucket *b, Entry e) {
    if (b->n == b->cap) {
        int64_t cap = b->cap ? b->cap * 2 : 256;
        Entry *v = PyMem_Realloc(b->v, (size_t)cap * sizeof(Entry));
        if (!v) { PyErr_NoMemory(); return -1; }
        b->v = v;
        b->cap = cap;
    }
    b->v[b->n++] = e;
    return 0;
}

static inline int bucket_of(uint64_t k, uint64_t last) {
    return k == last ? 0 : 64 - __builtin_clzll(k ^ last);
}

/* bucket 0: a binary heap by code (all its keys are equal) */
static int zero_push(Bucket *b, Entry e) {
    if (bucket_append(b, e) < 0) return -1;
    Entry *v = b->v;
    int64_t i = b->n - 1;
    while (i > 0) {
        int64_t up = (i - 1) >> 1;
        if (v[up].code <= e.code) break;
        v[i] = v[up];
        i = up;
    }
    v[i] = e;
    return 0;
}

static Entry zero_pop(Bucket *b) {
    Entry *v = b->v;
    Entry top = v[0];
    int64_t n = --b->n;
    if (n > 0) {
        Entry e = v[n];
        int64_t i = 0;
        for (;;) {
            int64_t c = 2 * i + 1;
            if (c >= n) break;
            if (c + 1 < n && v[c + 1].code < v[c].code) c++;
            if (v[c].code >= e.code) break;
            v[i] = v[c];
            i = c;
        }
        v[i] = e;
    }
    return top;
}

static int push(JS *js, double key, double g, int32_t code) {
    Entry e = {key, g, code};
    int b = bucket_of(key_bits(key), js->last);
    js->hsize++;
    return b == 0 ? zero_push(&js->buckets[0], e) : bucket_append(&js->buckets[b], e);
}

/* The least (distance, code) entry; the queue is not empty. */
static int pop(JS *js, Entry *out) {
    Bucket *z = &js->buckets[0];
    if (z->n == 0) {
        int i = 1;
        while (js->buckets[i].n == 0) i++;
        Bucket *b = &js->buckets[i];
        uint64_t m = key_bits(b->v[0].key);
        for (int64_t k = 1; k < b->n; k++) {
            uint64_t x = key_bits(b->v[k].key);
            if (x < m) m = x;
        }
        js->last = m;
        for (int64_t k = 0; k < b->n; k++) {
            Entry e = b->v[k];
            int t = bucket_of(key_bits(e.key), m);
            if ((t == 0 ? zero_push(z, e) : bucket_append(&js->buckets[t], e)) < 0) return -1;
        }
        b->n = 0;
    }
    js->hsize--;
    *out = zero_pop(z);
    return 0;
}

/* -- buffers -------------------------------------------------------------------------------------- */
typedef struct {
    Py_buffer views[12];
    int n;
} Bufs;

static const void *get_buf(Bufs *b, PyObject *obj, Py_ssize_t itemsize, Py_ssize_t min_items, const char *what) {
    if (b->n == (int)(sizeof b->views / sizeof b->views[0])) {
        PyErr_SetString(PyExc_SystemError, "joint kernel: too many buffers");
        return NULL;
    }
    Py_buffer *v = &b->views[b->n];
    if (PyObject_GetBuffer(obj, v, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    b->n++;
    if (v->len < itemsize * min_items || v->len % itemsize) {
        PyErr_Format(PyExc_ValueError, "joint kernel: %s has %zd bytes", what, v->len);
        return NULL;
    }
    return v->buf;
}

static void release_bufs(Bufs *b) {
    for (int i = 0; i < b->n; i++) PyBuffer_Release(&b->views[i]);
    b->n = 0;
}

static PyObject *search(PyObject *self, PyObject *args) {
    (void)self;
    long long N_, s0, budget;
    int K, rc, ry, nsig;
    PyObject *start, *start_vis_o, *n_letters_o, *sig_o, *goff_o, *gsig_o, *geoff_o, *es2_o, *ecost_o;
    PyObject *step_cb, *settle_cb, *periodic_cb, *lb_cb, *done_o, *unres_o;
    if (!PyArg_ParseTuple(args, "LiiiLO!OOi" "OOOOOOOOOOOO" "L", &N_, &K, &rc, &ry, &s0, &PyTuple_Type, &start,
                          &start_vis_o, &n_letters_o, &nsig, &sig_o, &goff_o, &gsig_o, &geoff_o, &es2_o, &ecost_o,
                          &step_cb, &settle_cb, &periodic_cb, &lb_cb, &done_o, &unres_o, &budget))
        return NULL;
    if (N_ <= 0 || K <= 0 || rc < 0 || ry < 0 || ry > 40 || rc + ry != K || nsig <= 0 || s0 < 0 || s0 >= N_ ||
        PyTuple_GET_SIZE(start) != K) {
        PyErr_SetString(PyExc_ValueError, "joint kernel: inconsistent sizes");
        return NULL;
    }
    JS js;
    memset(&js, 0, sizeof js);
    Bufs bufs;
    bufs.n = 0;
    PyObject *result = NULL;
    js.N = N_;
    js.K = K;
    js.rc = rc;
    js.ry = ry;
    js.nsig = nsig;
    js.step_cb = step_cb;
    js.settle_cb = settle_cb;
    js.periodic_cb = periodic_cb;
    js.lb_cb = lb_cb;
    const uint8_t *start_vis = get_buf(&bufs, start_vis_o, 1, K, "start_vis");
    if (!start_vis) goto fail;
    if (!(js.n_letters = get_buf(&bufs, n_letters_o, 4, K, "n_letters"))) goto fail;
    if (!(js.sig_letters = get_buf(&bufs, sig_o, 4, (Py_ssize_t)nsig * K, "sig_letters"))) goto fail;
    if (!(js.grp_off = get_buf(&bufs, goff_o, 4, N_ + 1, "grp_off"))) goto fail;
    Py_ssize_t ngroups = js.grp_off[N_];
    if (!(js.grp_sig = get_buf(&bufs, gsig_o, 4, ngroups, "grp_sig"))) goto fail;
    if (!(js.grp_eoff = get_buf(&bufs, geoff_o, 4, ngroups + 1, "grp_eoff"))) goto fail;
    Py_ssize_t nedges = js.grp_eoff[ngroups];
    if (!(js.e_s2 = get_buf(&bufs, es2_o, 4, nedges, "e_s2"))) goto fail;
    if (!(js.e_cost = get_buf(&bufs, ecost_o, 8, nedges, "e_cost"))) goto fail;
    if (!(js.done = get_buf(&bufs, done_o, 1, (Py_ssize_t)1 << ry, "done"))) goto fail;
    if (!(js.unres = get_buf(&bufs, unres_o, 1, (Py_ssize_t)1 << ry, "unres"))) goto fail;
    Py_ssize_t max_groups = 1;
    for (int64_t x = 0; x < N_; x++)
        if (js.grp_off[x + 1] - js.grp_off[x] > max_groups) max_groups = js.grp_off[x + 1] - js.grp_off[x];
    js.next_part = PyMem_Calloc((size_t)max_groups, sizeof(int64_t));
    if (!js.next_part) { PyErr_NoMemory(); goto fail; }
    for (Py_ssize_t g = 0; g < ngroups; g++)
        if (js.grp_sig[g] < 0 || js.grp_sig[g] >= nsig) { PyErr_SetString(PyExc_ValueError, "joint kernel: bad signature"); goto fail; }
    for (Py_ssize_t e = 0; e < nedges; e++)
        if (!(js.e_cost[e] >= 0.0) || js.e_cost[e] == HUGE_VAL) { PyErr_SetString(PyExc_ValueError, "joint kernel: a cost that is negative or not finite"); goto fail; }
    for (Py_ssize_t e = 0; e < nedges; e++)
        if (js.e_s2[e] < 0 || js.e_s2[e] >= N_) { PyErr_SetString(PyExc_ValueError, "joint kernel: bad edge"); goto fail; }
    for (Py_ssize_t x = 0; x < (Py_ssize_t)nsig * K; x++)
        if (js.sig_letters[x] < 0 || js.sig_letters[x] >= js.n_letters[x % K]) { PyErr_SetString(PyExc_ValueError, "joint kernel: bad letter"); goto fail; }

    js.tab = PyMem_Calloc((size_t)K, sizeof(int32_t *));
    js.vis = PyMem_Calloc((size_t)K, sizeof(uint8_t *));
    js.lb = PyMem_Calloc((size_t)K, sizeof(double *));
    js.vals = PyMem_Calloc((size_t)ry + 1, sizeof(double));
    js.order = PyMem_Calloc((size_t)ry + 1, sizeof(int));
    if (!js.lb || !js.vals || !js.order) { PyErr_NoMemory(); goto fail; }
    js.rows = PyMem_Calloc((size_t)K, sizeof(int64_t));
    js.scratch = PyMem_Calloc((size_t)K, sizeof(int32_t));
    js.buckets = PyMem_Calloc(65, sizeof(Bucket));
    if (!js.buckets) { PyErr_NoMemory(); goto fail; }
    if (!js.tab || !js.vis || !js.rows || !js.scratch) { PyErr_NoMemory(); goto fail; }
    for (int i = 0; i < K; i++) {
        long sid = PyLong_AsLong(PyTuple_GET_ITEM(start, i));
        if (sid == -1 && PyErr_Occurred()) goto fail;
        if (sid < DEAD || sid > INT32_MAX / 2) { PyErr_SetString(PyExc_ValueError, "joint kernel: bad start"); goto fail; }
        js.scratch[i] = (int32_t)sid;
        if (sid >= 0 && learn(&js, i, (int32_t)sid, start_vis[i]) < 0) goto fail;
    }
    js.dist_obj = PyByteArray_FromStringAndSize(NULL, 0);
    js.pred_obj = PyByteArray_FromStringAndSize(NULL, 0);
    if (!js.dist_obj || !js.pred_obj) goto fail;
    if (rehash(&js, 1024) < 0) goto fail;

    int64_t p0 = intern(&js);
    if (p0 < 0) goto fail;
    int64_t N = N_;
    int32_t code0 = (int32_t)(p0 * N + s0);
    int64_t reached = 0, pops = 0, edges = 0;
    int64_t limit_codes = budget > INT64_MAX / 8 ? INT64_MAX : 8 * budget;
    int ok = 1;
    double h0 = heuristic(&js, p0, s0);
    if (h0 != HUGE_VAL) {
        js.dist[code0] = 0.0;
        reached = 1;
        if (push(&js, h0, 0.0, code0) < 0) goto fail;
    }
    while (js.hsize > 0) {
        Entry top;
        if (pop(&js, &top) < 0) goto fail;
        int32_t code = top.code;
        double g = top.g, f = top.key;
        if (g != js.dist[code]) continue; /* a better entry of this code was queued since */
        pops++;
        int64_t p = code / N, s = code % N;
        int64_t M = js.valid[p];
        if (M >= 0 && !js.done[M]) {
            PyObject *sets = PyTuple_New(K);
            if (!sets) goto fail;
            for (int i = 0; i < K; i++) {
                PyObject *x = PyLong_FromLong(js.parts[p * K + i]);
                if (!x) { Py_DECREF(sets); goto fail; }
                PyTuple_SET_ITEM(sets, i, x);
            }
            PyObject *r = PyObject_CallFunction(settle_cb, "LdLN", (long long)code, g, (long long)M, sets);
            if (!r) goto fail;
            int stop = PyObject_IsTrue(r);
            Py_DECREF(r);
            if (stop < 0) goto fail;
            if (stop) break;
        }
        if (!(pops & 255)) {
            PyObject *r = PyObject_CallFunction(periodic_cb, "d", f);
            if (!r) goto fail;
            int stop = PyObject_IsTrue(r);
            Py_DECREF(r);
            if (stop < 0) goto fail;
            if (stop) break;
        }
        /* the successor parts first (interning in the reference's order), prefetching the targets'
         * distances, then the relaxations: the distance loads are the search's cache misses */
        int32_t g0 = js.grp_off[s], g1 = js.grp_off[s + 1];
        for (int32_t gi = g0; gi < g1; gi++) {
            int sig = js.grp_sig[gi];
            int64_t p2 = js.trans[p * nsig + sig];
            if (p2 == UNKNOWN) {
                p2 = successor(&js, p, sig);
                if (p2 == -2) goto fail;
            }
            js.next_part[gi - g0] = p2;
            if (p2 >= 0)
                for (int32_t e = js.grp_eoff[gi]; e < js.grp_eoff[gi + 1]; e++)
                    __builtin_prefetch(js.dist + p2 * N + js.e_s2[e]);
        }
        double *dist = js.dist;
        int32_t *pred = js.pred;
        for (int32_t gi = g0; gi < g1; gi++) {
            int64_t p2 = js.next_part[gi - g0];
            if (p2 < 0) continue;
            int64_t base = p2 * N;
            int32_t e1 = js.grp_eoff[gi + 1];
            edges += e1 - js.grp_eoff[gi];
            for (int32_t e = js.grp_eoff[gi]; e < e1; e++) {
                int32_t code2 = (int32_t)(base + js.e_s2[e]);
                double nd = g + js.e_cost[e];
                if (nd < dist[code2]) {
                    double h = heuristic(&js, p2, js.e_s2[e]);
                    if (h == HUGE_VAL) {
                        dist[code2] = -HUGE_VAL; /* no unresolved target from here, now or later */
                        continue;
                    }
                    if (dist[code2] == HUGE_VAL) reached++;
                    dist[code2] = nd;
                    pred[code2] = code;
                    double key = nd + h;
                    if (push(&js, key >= f ? key : f, nd, code2) < 0) goto fail;
                }
            }
        }
        if (reached > budget || js.nparts * N > limit_codes) { ok = 0; break; }
    }
    release_bufs(&bufs);
    if (PyByteArray_Resize(js.dist_obj, (Py_ssize_t)(js.nparts * N) * (Py_ssize_t)sizeof(double)) < 0) goto fail;
    if (PyByteArray_Resize(js.pred_obj, (Py_ssize_t)(js.nparts * N) * (Py_ssize_t)sizeof(int32_t)) < 0) goto fail;
    PyObject *parts = PyBytes_FromStringAndSize((const char *)js.parts, (Py_ssize_t)(js.nparts * K) * 4);
    if (!parts) goto fail;
    result = Py_BuildValue("OLLLNOO", ok ? Py_True : Py_False, (long long)reached, (long long)pops, (long long)edges,
                           parts, js.dist_obj, js.pred_obj);
fail:
    release_bufs(&bufs);
    js_free(&js);
    return result;
}

static PyMethodDef methods[] = {
    {"search", search, METH_VARARGS, "The joint search loop (see taskupdate_ros.synthesis.joint)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_jointc", "Compiled kernel of the joint search.", -1,
                                    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__jointc(void) {
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    if (PyModule_AddIntConstant(m, "ABI", 2) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
