/* The Python backend of dmp-cosim's FMI layer (layer.h): the model behind the FMI functions is
 * a pythonfmu slave class (the Python flavour of every FMU), reached through
 * fmu_sources/skins/export_adapter.py.
 *
 * - resources/dmpcosim_fmi.txt (written at build time) gives the GUID, the variable table, the
 *   slave's module and class, and the Python to embed in a host without one;
 * - Real values live in the slave's float64 array, which the layer reads and writes directly;
 * - a Python exception becomes fmi2Error (fmi2Discard in doStep) with its message logged;
 * - the embedded interpreter: in a process without Python, libpython (the path recorded at build
 *   time) is loaded with RTLD_GLOBAL and initialised once, never finalised, so a host that exits
 *   with or without fmi2FreeInstance exits cleanly; when the host's own Python is shutting down,
 *   every call is fatal without entering Python.
 *
 * No Python headers are needed: the few CPython functions used are looked up with dlsym.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <wchar.h>

#include "layer.h"

/* the Python-specific lines of dmpcosim_fmi.txt */
typedef struct {
    char module[256], class_name[256];
    char libpython[1024], python_home[1024], python_version[16];
} PythonConfig;

/* per instance: the adapter and its two hot methods */
/* ---- the CPython functions used (stable ABI, looked up at run time) ------------------------- */
typedef struct _object PyObject;
typedef long Py_ssize_t_;

static struct {
    int ready;
    int (*IsInitialized)(void);
    void (*InitializeEx)(int);
    void (*SetPythonHome)(const wchar_t *);
    wchar_t *(*DecodeLocale)(const char *, size_t *);
    void *(*EvalSaveThread)(void);
    int (*GILEnsure)(void);
    void (*GILRelease)(int);
    int (*IsFinalizing)(void);
    PyObject *(*ImportModule)(const char *);
    PyObject *(*GetAttr)(PyObject *, PyObject *);
    PyObject *(*CallFunction)(PyObject *, const char *, ...);
    PyObject *(*CallObject)(PyObject *, PyObject *);
    PyObject *(*VaBuildValue)(const char *, va_list);
    PyObject *(*InternFromString)(const char *);
    long (*LongAsLong)(PyObject *);
    long long (*LongAsLongLong)(PyObject *);
    PyObject *(*ErrOccurred)(void);
    void (*ErrFetch)(PyObject **, PyObject **, PyObject **);
    void (*ErrClear)(void);
    void (*DecRef)(PyObject *);
    void (*IncRef)(PyObject *);
    PyObject *(*ObjectStr)(PyObject *);
    const char *(*UnicodeAsUTF8)(PyObject *);
    PyObject *(*BytesFromStringAndSize)(const char *, Py_ssize_t_);
    int (*BytesAsStringAndSize)(PyObject *, char **, Py_ssize_t_ *);
    Py_ssize_t_ (*ListSize)(PyObject *);
    PyObject *(*ListGetItem)(PyObject *, Py_ssize_t_);
    PyObject *(*TupleGetItem)(PyObject *, Py_ssize_t_);
    PyObject *(*ListNew)(Py_ssize_t_);
    int (*ListSetItem)(PyObject *, Py_ssize_t_, PyObject *);
    PyObject *(*LongFromLong)(long);
    PyObject *(*FloatFromDouble)(double);
    PyObject *(*UnicodeFromString)(const char *);
    const char *(*GetVersion)(void);
    PyObject *(*SysGetObject)(const char *);
    int (*ListInsert)(PyObject *, Py_ssize_t_, PyObject *);
    int (*SequenceContains)(PyObject *, PyObject *);
} py;

static pthread_mutex_t py_lock = PTHREAD_MUTEX_INITIALIZER;
static int py_unusable; /* the interpreter cannot be used any more: every instance is fatal */


typedef struct {
    PyObject *adapter, *m_do_step, *m_refresh;
} Slave;

static PythonConfig *pyconfig(const Instance *c) { return (PythonConfig *)c->config.extra; }
static Slave *slave(const Instance *c) { return (Slave *)c->backend; }

/* ---- the configuration written by dmp-cosim build ------------------------------------------ */
static const char TYPE_CODES[] = "RIBS";

void backend_free_config(Config *cfg) {
    free(cfg->extra);
    cfg->extra = NULL;
}

int backend_read_config(const char *resources, Config *cfg, char *why, size_t why_size) {
    char path[2048];
    snprintf(path, sizeof path, "%s/%s", resources, CONFIG_FILE);
    FILE *f = fopen(path, "r");
    if (!f) { snprintf(why, why_size, "cannot read %s", path); return 0; }
    char line[2048], key[64], value[1800];
    unsigned vars_read = 0;
    memset(cfg, 0, sizeof *cfg);
    PythonConfig *pc = calloc(1, sizeof *pc);
    if (!pc) { fclose(f); snprintf(why, why_size, "out of memory"); return 0; }
    cfg->extra = pc;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        if (cfg->vars && vars_read < cfg->n_vars) {
            unsigned vr;
            char t, ca, va, in, name[512];
            if (sscanf(line, "%u %c %c %c %c %511[^\n]", &vr, &t, &ca, &va, &in, name) != 6 || vr >= cfg->n_vars ||
                !strchr(TYPE_CODES, t) || cfg->vars[vr].type) {
                snprintf(why, why_size, "%s: bad variable line '%s'", path, line);
                fclose(f);
                layer_free_config(cfg);
                return 0;
            }
            cfg->vars[vr] = (VarInfo){t, ca, va, in, strdup(name), 1};
            vars_read++;
            continue;
        }
        value[0] = 0;
        if (sscanf(line, "%63s %1799[^\n]", key, value) < 1) continue;
        if (!strcmp(key, "guid")) snprintf(cfg->guid, sizeof cfg->guid, "%s", value);
        else if (!strcmp(key, "module")) snprintf(pc->module, sizeof pc->module, "%s", value);
        else if (!strcmp(key, "class")) snprintf(pc->class_name, sizeof pc->class_name, "%s", value);
        else if (!strcmp(key, "libpython")) snprintf(pc->libpython, sizeof pc->libpython, "%s", value);
        else if (!strcmp(key, "python_home")) snprintf(pc->python_home, sizeof pc->python_home, "%s", value);
        else if (!strcmp(key, "python_version"))
            snprintf(pc->python_version, sizeof pc->python_version, "%s", value);
        else if (!strcmp(key, "array")) { /* "array <first value reference> <elements>", after the variables */
            unsigned first, count;
            if (!cfg->vars || vars_read != cfg->n_vars || sscanf(value, "%u %u", &first, &count) != 2 ||
                !layer_declare_array(cfg, first, count)) {
                snprintf(why, why_size, "%s: bad array line '%s'", path, line);
                fclose(f);
                layer_free_config(cfg);
                return 0;
            }
        } else if (!strcmp(key, "variables") && !cfg->vars) {
            cfg->n_vars = (unsigned)strtoul(value, NULL, 10);
            cfg->vars = calloc(cfg->n_vars ? cfg->n_vars : 1, sizeof(VarInfo));
        }
    }
    fclose(f);
    if (!cfg->guid[0] || !pc->module[0] || !pc->class_name[0] || !cfg->vars || vars_read != cfg->n_vars) {
        snprintf(why, why_size, "%s is incomplete", path);
        layer_free_config(cfg);
        return 0;
    }
    return 1;
}

/* ---- the interpreter ----------------------------------------------------------------------- */
#define LOOKUP(field, symbol, required)                                                        \
    do {                                                                                       \
        *(void **)(&py.field) = dlsym(lib, symbol);                                            \
        if (!py.field && required) { snprintf(why, why_size, "libpython lacks %s", symbol); return 0; } \
    } while (0)

static int bind_python(void *lib, char *why, size_t why_size) {
    LOOKUP(IsInitialized, "Py_IsInitialized", 1);
    LOOKUP(InitializeEx, "Py_InitializeEx", 1);
    LOOKUP(SetPythonHome, "Py_SetPythonHome", 0);
    LOOKUP(DecodeLocale, "Py_DecodeLocale", 0);
    LOOKUP(EvalSaveThread, "PyEval_SaveThread", 1);
    LOOKUP(GILEnsure, "PyGILState_Ensure", 1);
    LOOKUP(GILRelease, "PyGILState_Release", 1);
    LOOKUP(IsFinalizing, "Py_IsFinalizing", 0);
    if (!py.IsFinalizing) LOOKUP(IsFinalizing, "_Py_IsFinalizing", 0);
    LOOKUP(ImportModule, "PyImport_ImportModule", 1);
    LOOKUP(GetAttr, "PyObject_GetAttr", 1);
    LOOKUP(CallFunction, "PyObject_CallFunction", 1);
    LOOKUP(CallObject, "PyObject_CallObject", 1);
    LOOKUP(VaBuildValue, "Py_VaBuildValue", 1);
    LOOKUP(InternFromString, "PyUnicode_InternFromString", 1);
    LOOKUP(LongAsLong, "PyLong_AsLong", 1);
    LOOKUP(LongAsLongLong, "PyLong_AsLongLong", 1);
    LOOKUP(ErrOccurred, "PyErr_Occurred", 1);
    LOOKUP(ErrFetch, "PyErr_Fetch", 1);
    LOOKUP(ErrClear, "PyErr_Clear", 1);
    LOOKUP(DecRef, "Py_DecRef", 1);
    LOOKUP(IncRef, "Py_IncRef", 1);
    LOOKUP(ObjectStr, "PyObject_Str", 1);
    LOOKUP(UnicodeAsUTF8, "PyUnicode_AsUTF8", 1);
    LOOKUP(BytesFromStringAndSize, "PyBytes_FromStringAndSize", 1);
    LOOKUP(BytesAsStringAndSize, "PyBytes_AsStringAndSize", 1);
    LOOKUP(ListSize, "PyList_Size", 1);
    LOOKUP(ListGetItem, "PyList_GetItem", 1);
    LOOKUP(TupleGetItem, "PyTuple_GetItem", 1);
    LOOKUP(ListNew, "PyList_New", 1);
    LOOKUP(ListSetItem, "PyList_SetItem", 1);
    LOOKUP(LongFromLong, "PyLong_FromLong", 1);
    LOOKUP(FloatFromDouble, "PyFloat_FromDouble", 1);
    LOOKUP(UnicodeFromString, "PyUnicode_FromString", 1);
    LOOKUP(GetVersion, "Py_GetVersion", 1);
    LOOKUP(SysGetObject, "PySys_GetObject", 1);
    LOOKUP(ListInsert, "PyList_Insert", 1);
    LOOKUP(SequenceContains, "PySequence_Contains", 1);
    return 1;
}

/* The process's Python (a Python host), else the recorded libpython, initialised once. */
static int ensure_python(const PythonConfig *cfg, char *why, size_t why_size) {
    int ok = 1;
    pthread_mutex_lock(&py_lock);
    if (py.ready) goto done;
    void *lib = dlopen(NULL, RTLD_NOW);
    if (!lib || !dlsym(lib, "Py_IsInitialized") || !dlsym(lib, "PyGILState_Ensure")) {
        if (!cfg->libpython[0]) {
            snprintf(why, why_size, "no Python in this process and no libpython recorded in %s", CONFIG_FILE);
            ok = 0;
            goto done;
        }
        lib = dlopen(cfg->libpython, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
        if (!lib) {
            snprintf(why, why_size, "cannot load %s: %s", cfg->libpython, dlerror());
            ok = 0;
            goto done;
        }
    }
    if (!bind_python(lib, why, why_size)) { ok = 0; goto done; }
    if (!py.IsInitialized()) {
        char os_py[1200];
        snprintf(os_py, sizeof os_py, "%s/lib/python%s/os.py", cfg->python_home, cfg->python_version);
        struct stat st;
        if (!cfg->python_home[0] || stat(os_py, &st) != 0) {
            snprintf(why, why_size, "the Python standard library is not at %s (python_home in %s)", os_py,
                     CONFIG_FILE);
            ok = 0;
            goto done;
        }
        if (py.SetPythonHome && py.DecodeLocale) {
            static wchar_t *home; /* must outlive the interpreter */
            home = py.DecodeLocale(cfg->python_home, NULL);
            if (home) py.SetPythonHome(home);
        }
        py.InitializeEx(0);      /* no signal handlers: the host keeps its own */
        (void)py.EvalSaveThread(); /* release the GIL: every call takes it with PyGILState_Ensure */
    }
    if (cfg->python_version[0]) {
        const char *running = py.GetVersion();
        size_t n = strlen(cfg->python_version);
        if (strncmp(running, cfg->python_version, n) != 0 || (running[n] != '.' && running[n] != ' ')) {
            snprintf(why, why_size, "the FMU was built for Python %s, this process runs Python %s",
                     cfg->python_version, running);
            ok = 0;
            goto done;
        }
    }
    py.ready = 1;
done:
    pthread_mutex_unlock(&py_lock);
    return ok;
}

/* Whether this host thread holds a lasting count on its Python thread state (one per FMU binary). */
static _Thread_local int thread_state_kept;

/* Take the GIL for a call into Python. In a host thread Python does not know (the worker threads of
 * Ecos and libcosim), PyGILState_Ensure makes a thread state and the matching Release destroys it:
 * some 15 us and an mmap/munmap of its frame stack on every FMI call that enters Python. The first
 * call of each thread therefore takes one more count that is never released, so the thread state
 * lives as long as the thread, and later calls only take and drop the GIL. Harmless in a Python
 * thread (its thread state is Python's own, deleted by Python when the thread ends). */
static int gil(void) {
    int g = py.GILEnsure();
    if (!thread_state_kept) {
        thread_state_kept = 1;
        (void)py.GILEnsure(); /* the thread state now outlives this call: its count never drops to 0 */
    }
    return g;
}
static void ungil(int g) { py.GILRelease(g); }

/* The pending Python exception as text (cleared). */
static void exception_text(char *out, size_t size) {
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    py.ErrFetch(&type, &value, &tb);
    snprintf(out, size, "unknown Python error");
    PyObject *text = value ? py.ObjectStr(value) : (type ? py.ObjectStr(type) : NULL);
    if (text) {
        const char *s = py.UnicodeAsUTF8(text);
        if (s) snprintf(out, size, "%s", s);
        py.DecRef(text);
    }
    py.ErrClear();
    if (type) py.DecRef(type);
    if (value) py.DecRef(value);
    if (tb) py.DecRef(tb);
}

/* The names the layer looks up (attribute names, and the slave's module and class names, which
 * Python looks up in turn), each one Python string made once and kept for the process. CPython's
 * type attribute cache (3.11) keys its 4096 entries on the name object's address and keeps a
 * reference to it: a new string per call (PyObject_GetAttrString, PyObject_CallMethod, a "s"
 * argument) took new entries on every fmi2Instantiate, some 250 kB until the cache was full
 * (issue 22). */
#define NAME_SLOTS 64
static struct {
    char *text;
    PyObject *object;
} names[NAME_SLOTS];

/* A new reference to the kept string for text (the GIL held, which also guards the table); NULL
 * with a Python error if it cannot be made. Past the table's end: a string of its own. */
static PyObject *name_object(const char *text) {
    int i = 0;
    for (; i < NAME_SLOTS && names[i].text; i++)
        if (!strcmp(names[i].text, text)) {
            py.IncRef(names[i].object);
            return names[i].object;
        }
    PyObject *object = py.InternFromString(text);
    if (object && i < NAME_SLOTS && (names[i].text = strdup(text)) != NULL) {
        names[i].object = object;
        py.IncRef(object); /* the table's reference: kept for the process */
    }
    return object;
}

static PyObject *attr(PyObject *object, const char *text) {
    PyObject *n = name_object(text);
    if (!n) return NULL;
    PyObject *value = py.GetAttr(object, n);
    py.DecRef(n);
    return value;
}

/* object.method(*args), args built from the Py_BuildValue format (NULL: no arguments). */
static PyObject *call_method(PyObject *object, const char *method, const char *format, ...) {
    PyObject *bound = attr(object, method), *args = NULL, *result = NULL;
    if (!bound) return NULL;
    if (format) {
        char tuple_format[16];
        snprintf(tuple_format, sizeof tuple_format, "(%s)", format); /* always a tuple, also for one item */
        va_list ap;
        va_start(ap, format);
        args = py.VaBuildValue(tuple_format, ap);
        va_end(ap);
    }
    if (args || !format) result = py.CallObject(bound, args);
    if (args) py.DecRef(args);
    py.DecRef(bound);
    return result;
}

/* Forward the slave's queued log messages: [(status, category, text), ...]. */
static void forward_messages(Instance *c) {
    if (!slave(c) || !slave(c)->adapter) return;
    PyObject *list = call_method(slave(c)->adapter, "take_messages", NULL);
    if (!list) { py.ErrClear(); return; }
    Py_ssize_t_ n = py.ListSize(list);
    for (Py_ssize_t_ i = 0; i < n; i++) {
        PyObject *item = py.ListGetItem(list, i);
        long status = py.LongAsLong(py.TupleGetItem(item, 0));
        const char *category = py.UnicodeAsUTF8(py.TupleGetItem(item, 1));
        const char *text = py.UnicodeAsUTF8(py.TupleGetItem(item, 2));
        if (py.ErrOccurred()) { py.ErrClear(); continue; }
        layer_emit(c, (fmi2Status)status, category ? category : "logAll", text ? text : "");
    }
    py.DecRef(list);
}


/* The result of an adapter call as an adapter code; a Python exception is logged, A_ERROR. */
static int code_of(Instance *c, const char *function, PyObject *result) {
    if (!result) {
        char text[MESSAGE_CHARS];
        exception_text(text, sizeof text);
        layer_log(c, fmi2Error, "%s: %s", function, text);
        return A_ERROR;
    }
    long code = py.LongAsLong(result);
    py.DecRef(result);
    if (code == -1 && py.ErrOccurred()) {
        py.ErrClear();
        layer_log(c, fmi2Error, "%s: the slave answered no status", function);
        return A_ERROR;
    }
    if (code & A_MESSAGES) forward_messages(c);
    return (int)(code & 0xff);
}

/* After the adapter made a new slave (instantiate, reset) or restored one: its value array. */
static int attach(Instance *c, const char *function) {
    Slave *s = slave(c);
    PyObject *address = attr(s->adapter, "address");
    PyObject *feed = attr(s->adapter, "feedthrough");
    if (!address || !feed) {
        char text[MESSAGE_CHARS];
        exception_text(text, sizeof text);
        layer_log(c, fmi2Error, "%s: the adapter has no value array: %s", function, text);
        if (address) py.DecRef(address);
        if (feed) py.DecRef(feed);
        return 0;
    }
    c->values = (double *)(uintptr_t)py.LongAsLongLong(address);
    c->feedthrough = (int)py.LongAsLong(feed);
    py.DecRef(address);
    py.DecRef(feed);
    return c->values != NULL;
}

static void drop_methods(Slave *s) {
    if (s->m_do_step) py.DecRef(s->m_do_step);
    if (s->m_refresh) py.DecRef(s->m_refresh);
    s->m_do_step = s->m_refresh = NULL;
}

static int bind_methods(Slave *s) {
    drop_methods(s);
    s->m_do_step = attr(s->adapter, "do_step");
    s->m_refresh = attr(s->adapter, "refresh");
    if (!s->m_do_step || !s->m_refresh) { py.ErrClear(); return 0; }
    return 1;
}

int backend_usable(void) {
    if (!py_unusable && py.IsFinalizing && py.IsFinalizing()) py_unusable = 1; /* the host's Python is exiting */
    return !py_unusable;
}

/* ---- instantiate / free -------------------------------------------------------------------- */
int backend_instantiate(Instance *c, const char *folder, int visible, char *why, size_t why_size) {
    const PythonConfig *pc = pyconfig(c);
    if (py_unusable) { snprintf(why, why_size, "the Python interpreter is no longer usable"); return 0; }
    if (!ensure_python(pc, why, why_size)) return 0;
    Slave *s = calloc(1, sizeof *s);
    if (!s) { snprintf(why, why_size, "out of memory"); return 0; }
    c->backend = s;
    int g = gil();
    int ok = 0;
    if (py.IsFinalizing && py.IsFinalizing()) {
        snprintf(why, why_size, "the Python interpreter is shutting down");
    } else {
        /* the FMU's resources on sys.path for its slave script, which imports the FMU's own copy of
         * its packages apart from any other in the process (co_sim/export/targets.py ISOLATED_IMPORT)
         * and gives the adapter's instantiate of that copy */
        PyObject *path = py.SysGetObject("path"), *entry = py.UnicodeFromString(folder);
        if (path && entry && py.SequenceContains(path, entry) == 0) py.ListInsert(path, 0, entry);
        if (entry) py.DecRef(entry);
        py.ErrClear();
        PyObject *script = py.ImportModule(pc->module), *adapter_module = NULL;
        PyObject *factory = script ? attr(script, "dmpcosim_instantiate") : NULL;
        if (script && !factory) { /* a slave script of one's own (package_fmu): the adapter on sys.path */
            py.ErrClear();
            adapter_module = py.ImportModule("fmu_sources.skins.export_adapter");
            factory = adapter_module ? attr(adapter_module, "instantiate") : NULL;
        }
        PyObject *module = name_object(pc->module), *class_name = name_object(pc->class_name);
        if (factory && module && class_name)
            s->adapter = py.CallFunction(factory, "sOOsi", folder, module, class_name, c->name, visible != 0);
        if (module) py.DecRef(module);
        if (class_name) py.DecRef(class_name);
        if (!s->adapter) {
            char text[MESSAGE_CHARS];
            exception_text(text, sizeof text);
            snprintf(why, why_size, "the Python slave %s.%s could not be made: %s", pc->module, pc->class_name, text);
        } else {
            forward_messages(c);
            if (c->standard == 3) { /* the adapter's messages in FMI 3.0's words */
                PyObject *done = call_method(s->adapter, "set_fmi_version", "i", 3);
                if (done) py.DecRef(done);
                else py.ErrClear();
            }
            ok = attach(c, c->function) && bind_methods(s);
            if (!ok) snprintf(why, why_size, "the Python slave %s.%s has no value array", pc->module, pc->class_name);
        }
        if (factory) py.DecRef(factory);
        if (script) py.DecRef(script);
        if (adapter_module) py.DecRef(adapter_module);
    }
    if (!ok && s->adapter) {
        drop_methods(s);
        py.DecRef(s->adapter);
        s->adapter = NULL;
    }
    ungil(g);
    if (!ok) {
        free(s);
        c->backend = NULL;
    }
    return ok;
}

void backend_free(Instance *c) {
    Slave *s = slave(c);
    if (!s) return;
    if (s->adapter && !py_unusable && !(py.IsFinalizing && py.IsFinalizing())) {
        int g = gil();
        PyObject *r = call_method(s->adapter, "free", NULL);
        if (r) py.DecRef(r);
        else py.ErrClear();
        drop_methods(s);
        py.DecRef(s->adapter);
        ungil(g);
    }
    free(s);
    c->backend = NULL;
}

/* ---- the life cycle ------------------------------------------------------------------------ */
/* A life-cycle call of the adapter with no arguments (or setup_experiment's three doubles). */
static int call_adapter(Instance *c, const char *function, const char *method, int with_times, double a, double b,
                        double d) {
    int g = gil();
    PyObject *result = with_times ? call_method(slave(c)->adapter, method, "ddd", a, b, d)
                                  : call_method(slave(c)->adapter, method, NULL);
    int code = code_of(c, function, result);
    ungil(g);
    return code;
}

int backend_setup_experiment(Instance *c, double start, double stop, double tolerance) {
    return call_adapter(c, c->function, "setup_experiment", 1, start, stop, tolerance);
}
int backend_enter_initialization(Instance *c) {
    return call_adapter(c, c->function, "enter_initialization_mode", 0, 0.0, 0.0, 0.0);
}
int backend_exit_initialization(Instance *c) {
    return call_adapter(c, c->function, "exit_initialization_mode", 0, 0.0, 0.0, 0.0);
}
int backend_terminate(Instance *c) { return call_adapter(c, c->function, "terminate", 0, 0.0, 0.0, 0.0); }

int backend_reset(Instance *c) {
    Slave *s = slave(c);
    int g = gil();
    int code = code_of(c, c->function, call_method(s->adapter, "reset", NULL));
    if (code <= A_WARNING && !(attach(c, c->function) && bind_methods(s))) code = A_ERROR;
    ungil(g);
    return code;
}

int backend_refresh(Instance *c, int inputs_changed) {
    int g = gil();
    int code = code_of(c, c->function, py.CallFunction(slave(c)->m_refresh, "i", inputs_changed));
    ungil(g);
    return code;
}

int backend_do_step(Instance *c, double t, double h, int inputs_changed) {
    int g = gil();
    int code = code_of(c, c->function, py.CallFunction(slave(c)->m_do_step, "ddi", t, h, inputs_changed));
    ungil(g);
    return code;
}

/* ---- values -------------------------------------------------------------------------------- */

int backend_set_values(Instance *c, char type, const fmi2ValueReference *vr, size_t nvr, const void *in) {
    const char *function = c->function;
    int g = gil();
    PyObject *vrs = py.ListNew((Py_ssize_t_)nvr), *vals = py.ListNew((Py_ssize_t_)nvr);
    for (size_t i = 0; i < nvr; i++) {
        py.ListSetItem(vrs, (Py_ssize_t_)i, py.LongFromLong((long)vr[i]));
        PyObject *v;
        if (type == 'R') v = py.FloatFromDouble(((const double *)in)[i]);
        else if (type == 'S') v = py.UnicodeFromString(((const fmi2String *)in)[i]);
        else v = py.LongFromLong((long)((const int *)in)[i]);
        if (!v) { py.ErrClear(); v = py.UnicodeFromString("?"); } /* not UTF-8: refused by the slave */
        py.ListSetItem(vals, (Py_ssize_t_)i, v);
    }
    int code = code_of(c, function, call_method(slave(c)->adapter, "set_values", "COO", type, vrs, vals));
    py.DecRef(vrs);
    py.DecRef(vals);
    ungil(g);
    return code;
}

int backend_get_values(Instance *c, char type, const fmi2ValueReference *vr, size_t nvr, void *out) {
    const char *function = c->function;
    int g = gil();
    PyObject *vrs = py.ListNew((Py_ssize_t_)nvr);
    for (size_t i = 0; i < nvr; i++) py.ListSetItem(vrs, (Py_ssize_t_)i, py.LongFromLong((long)vr[i]));
    PyObject *list = call_method(slave(c)->adapter, "get_values", "CO", type, vrs);
    py.DecRef(vrs);
    char text[MESSAGE_CHARS];
    if (!list || py.ListSize(list) != (Py_ssize_t_)nvr) {
        if (!list) exception_text(text, sizeof text);
        else snprintf(text, sizeof text, "the slave answered the wrong number of values");
        if (list) py.DecRef(list);
        ungil(g);
        layer_log(c, fmi2Error, "%s: %s", function, text);
        return A_ERROR;
    }
    const char **texts = type == 'S' ? calloc(nvr, sizeof(char *)) : NULL;
    for (size_t i = 0; i < nvr; i++) {
        PyObject *item = py.ListGetItem(list, (Py_ssize_t_)i);
        if (type == 'S') {
            if (texts) texts[i] = py.UnicodeAsUTF8(item);
        } else {
            long v = py.LongAsLong(item);
            ((int *)out)[i] = (type == 'B') ? (v != 0) : (int)v;
        }
    }
    int ok = !py.ErrOccurred();
    if (!ok) exception_text(text, sizeof text);
    else if (type == 'S' && !(texts && layer_keep_strings(c, texts, nvr, (fmi2String *)out)))
        ok = 0, snprintf(text, sizeof text, "out of memory");
    free(texts);
    py.DecRef(list);
    ungil(g);
    if (!ok) {
        layer_log(c, fmi2Error, "%s: %s", function, text);
        return A_ERROR;
    }
    return A_OK;
}

/* ---- FMU states ---------------------------------------------------------------------------- */
int backend_get_state(Instance *c, unsigned char **payload, size_t *size) {
    int g = gil();
    PyObject *bytes = call_method(slave(c)->adapter, "get_state", NULL);
    char *data = NULL;
    Py_ssize_t_ n = 0;
    if (!bytes || py.BytesAsStringAndSize(bytes, &data, &n) != 0) {
        char text[MESSAGE_CHARS];
        exception_text(text, sizeof text);
        if (bytes) py.DecRef(bytes);
        ungil(g);
        layer_log(c, fmi2Error, "%s: %s", c->function, text);
        return A_ERROR;
    }
    *payload = malloc(n ? (size_t)n : 1);
    if (*payload) memcpy(*payload, data, (size_t)n);
    *size = (size_t)n;
    py.DecRef(bytes);
    ungil(g);
    if (!*payload) {
        layer_log(c, fmi2Error, "%s: out of memory", c->function);
        return A_ERROR;
    }
    return A_OK;
}

int backend_set_state(Instance *c, const unsigned char *payload, size_t size) {
    int g = gil();
    PyObject *bytes = py.BytesFromStringAndSize((const char *)payload, (Py_ssize_t_)size);
    int code = bytes ? code_of(c, c->function, call_method(slave(c)->adapter, "set_state", "O", bytes))
                     : A_ERROR;
    if (bytes) py.DecRef(bytes);
    if (code <= A_WARNING && !attach(c, c->function)) code = A_ERROR;
    ungil(g);
    return code;
}
