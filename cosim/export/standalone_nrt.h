/* The part of numba's runtime (NRT, numba/core/runtime/nrt.cpp) that a kernel needs when it
 * allocates an array (np.empty in a pendulum's step): its memory-info block, allocated and freed
 * with the C library.  The layout is numba's MemInfo (numba >= 0.59), read by the inlined
 * reference counting and data access of the kernel's own code. */
#include <stdint.h>

typedef struct {
    size_t refct;
    void (*dtor)(void *data, size_t size, void *info);
    void *dtor_info;
    void *data;
    size_t size;
    void *external_allocator;
} NrtMemInfo;

void *NRT_MemInfo_alloc_aligned(size_t size, unsigned align) {
    size_t header = sizeof(NrtMemInfo);
    char *base = malloc(header + size + 2 * (size_t)align);
    NrtMemInfo *mi = (NrtMemInfo *)base;
    uintptr_t data;
    if (!base) {
        kernel_failed = 1;
        return NULL;
    }
    data = (uintptr_t)(base + header);
    if (align > 1 && data % align) data += align - data % align;
    mi->refct = 1;
    mi->dtor = NULL;
    mi->dtor_info = NULL;
    mi->data = (void *)data;
    mi->size = size;
    mi->external_allocator = NULL;
    return mi;
}

void NRT_MemInfo_call_dtor(void *meminfo) {
    NrtMemInfo *mi = meminfo;
    if (mi->dtor) mi->dtor(mi->data, mi->size, mi->dtor_info);
    free(mi);
}

void NRT_Free(void *pointer) { free(pointer); }
