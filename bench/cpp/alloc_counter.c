/* A heap-allocation counter to preload (LD_PRELOAD) into a Python process: malloc and its family
 * are interposed and forward to glibc's own allocator (__libc_malloc etc.); operator new reaches
 * them through malloc. While a thread has counting on, each allocation it makes adds one.
 *
 * hqp._core's step switches counting on around the C++ tick when this library is loaded
 * (its weak reference to hqp_allocations_count resolves here), so that bench/allocations.py
 * reads the tick's own allocations, none of Python's. Built by bench/allocations.py. */
#define _GNU_SOURCE
#include <errno.h>
#include <stddef.h>
#include <stdint.h>

void* __libc_malloc(size_t size);
void* __libc_calloc(size_t count, size_t size);
void* __libc_realloc(void* pointer, size_t size);
void __libc_free(void* pointer);
void* __libc_memalign(size_t alignment, size_t size);

static __thread int counting = 0;
static long allocations = 0;

/* counting on (1) or off (0) for the calling thread */
void hqp_allocations_count(int on) { counting = on; }
/* the allocations counted since the last read */
long hqp_allocations_read(void) {
  long n = allocations;
  allocations = 0;
  return n;
}

static inline void note(void) {
  if (counting) ++allocations;
}

void* malloc(size_t size) {
  note();
  return __libc_malloc(size);
}
void* calloc(size_t count, size_t size) {
  note();
  return __libc_calloc(count, size);
}
void* realloc(void* pointer, size_t size) {
  note();
  return __libc_realloc(pointer, size);
}
void* reallocarray(void* pointer, size_t count, size_t size) {
  if (size && count > SIZE_MAX / size) {
    errno = ENOMEM;
    return NULL;
  }
  note();
  return __libc_realloc(pointer, count * size);
}
void free(void* pointer) { __libc_free(pointer); }
void* memalign(size_t alignment, size_t size) {
  note();
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(size_t alignment, size_t size) {
  note();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, size_t alignment, size_t size) {
  if (alignment % sizeof(void*) != 0 || (alignment & (alignment - 1)) != 0) return EINVAL;
  note();
  void* pointer = __libc_memalign(alignment, size);
  if (!pointer) return ENOMEM;
  *out = pointer;
  return 0;
}
