// Compile-time head sizes for the linear attention's per-head loops: a loop written as
// `template <int64_t kDh> NameBody(...)` (kDh > 0 fixes the head size, 0 reads it from the `dh`
// argument) is compiled, multiversioned, once per head size as Name16, Name32 or NameAny, so that
// GCC unrolls a fixed head's rows. ARGS and CALL are parenthesised parameter and argument lists.
#pragma once

#include "kernels/kernel_multiversion.h"

#define LOFLAT_UNPAREN(...) __VA_ARGS__
#define LOFLAT_HEAD_SIZE_VARIANT(Name, Suffix, kDh, ARGS, CALL) \
  LOFLAT_MULTIVERSION void Name##Suffix(LOFLAT_UNPAREN ARGS) {  \
    Name##Body<kDh>(LOFLAT_UNPAREN CALL);                       \
  }
#define LOFLAT_HEAD_SIZE_CASE(Name, kDh, CALL) \
  if (dh == kDh) return Name##kDh(LOFLAT_UNPAREN CALL);

// Name32 and NameAny, and Name calling the one for `dh`: for loops that a fixed 16-wide head
// makes slower (the backward).
#define LOFLAT_HEAD_SIZE_VARIANTS_32(Name, ARGS, CALL) \
  LOFLAT_HEAD_SIZE_VARIANT(Name, 32, 32, ARGS, CALL)   \
  LOFLAT_HEAD_SIZE_VARIANT(Name, Any, 0, ARGS, CALL)   \
  void Name(LOFLAT_UNPAREN ARGS) {                     \
    LOFLAT_HEAD_SIZE_CASE(Name, 32, CALL)              \
    Name##Any(LOFLAT_UNPAREN CALL);                    \
  }
