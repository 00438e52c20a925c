#pragma once
// Cache-line aligned storage for the hot arrays (one per field, as SIMD loads want them).
#include <algorithm>
#include <cstddef>
#include <cstdlib>
#include <memory>
#include <new>
#include <utility>
#include <vector>

namespace dem {

inline constexpr std::size_t kCacheLine = 64;

template <class T>
struct AlignedAllocator {
  using value_type = T;
  AlignedAllocator() = default;
  template <class U>
  AlignedAllocator(const AlignedAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) {
    const std::size_t bytes = ((n * sizeof(T) + kCacheLine - 1) / kCacheLine) * kCacheLine;
    void* p = std::aligned_alloc(kCacheLine, bytes == 0 ? kCacheLine : bytes);
    if (p == nullptr) throw std::bad_alloc();
    return static_cast<T*>(p);
  }
  void deallocate(T* p, std::size_t) noexcept { std::free(p); }
  template <class U>
  bool operator==(const AlignedAllocator<U>&) const noexcept {
    return true;
  }
};

template <class T>
using AlignedVector = std::vector<T, AlignedAllocator<T>>;

// A std::allocator whose resize() leaves new elements uninitialised (default-initialised): for
// scratch buffers grown to an upper bound and then written, where zero filling would cost as
// much as the work (the list builders: docs/performance/HISTORY.md).
template <class T>
struct UninitAllocator : std::allocator<T> {
  using value_type = T;
  template <class U>
  struct rebind {
    using other = UninitAllocator<U>;
  };
  UninitAllocator() = default;
  template <class U>
  UninitAllocator(const UninitAllocator<U>&) noexcept {}
  template <class U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

template <class T>
using ScratchVector = std::vector<T, UninitAllocator<T>>;

// Makes v's storage hold `count` elements with every page touched, its size unchanged: the first
// touch of a page costs ~14 us on the target VMs, so buffers that later passes fill are touched
// where the time is spent anyway (a full rebuild), not in the first pass that needs them. Storage
// already that large is taken as touched; growing, it takes a quarter more (so that a list that
// breathes by a few pairs does not move to fresh pages at every rebuild).
template <class V>
void prefault(V& v, std::size_t count) {
  if (v.capacity() >= count) return;
  const std::size_t size = v.size(), room = count + count / 4;
  v.reserve(room);
  v.resize(room);
  std::fill(v.begin() + std::ptrdiff_t(size), v.end(), typename V::value_type{});
  v.resize(size);
}

}  // namespace dem
