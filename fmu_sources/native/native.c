/* The helpers every C core shares (native.h). */
#include "native.h"

#include <stdarg.h>
#include <stdio.h>

NativeStatus native_refuse(char *why, size_t why_size, NativeStatus status, const char *fmt, ...) {
    if (why && why_size) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(why, why_size, fmt, ap);
        va_end(ap);
    }
    return status;
}
