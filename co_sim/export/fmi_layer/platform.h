/* What the FMI layer needs of the operating system: a mutex and "is this a folder". POSIX and Win32. */
#ifndef DMPCOSIM_PLATFORM_H
#define DMPCOSIM_PLATFORM_H

#ifdef _WIN32
#include <windows.h>
#include <sys/stat.h>
typedef SRWLOCK layer_mutex;
#define LAYER_MUTEX_INIT SRWLOCK_INIT
#define layer_lock(m) AcquireSRWLockExclusive(m)
#define layer_unlock(m) ReleaseSRWLockExclusive(m)
static int is_folder(const char *path) {
    struct _stat64 st;
    return _stat64(path, &st) == 0 && (st.st_mode & _S_IFDIR);
}
#else
#include <pthread.h>
#include <sys/stat.h>
typedef pthread_mutex_t layer_mutex;
#define LAYER_MUTEX_INIT PTHREAD_MUTEX_INITIALIZER
#define layer_lock(m) pthread_mutex_lock(m)
#define layer_unlock(m) pthread_mutex_unlock(m)
static int is_folder(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}
#endif

#endif
