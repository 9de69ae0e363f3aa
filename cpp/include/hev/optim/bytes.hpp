#pragma once
// The byte layout of checkpoints (native byte order): fixed-size values as their bytes, vectors
// of doubles and strings as a 64-bit length and their payload. The GA's checkpoint and the
// benchmark optimizer's workflow state both use it; a reader that runs out of bytes or meets a
// length it did not expect throws InputError naming the file, so a corrupt file is refused,
// never read past its end.
#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "hev/errors.hpp"

namespace hev::optim {

class ByteWriter {
public:
    template <class T>
    void put(const T& v) {
        static_assert(std::is_trivially_copyable_v<T>);
        const auto* p = reinterpret_cast<const char*>(&v);
        buf_.insert(buf_.end(), p, p + sizeof(T));
    }
    void put(const std::vector<double>& v) {
        put(static_cast<std::uint64_t>(v.size()));
        const auto* p = reinterpret_cast<const char*>(v.data());
        buf_.insert(buf_.end(), p, p + v.size() * sizeof(double));
    }
    void put(const std::string& v) {
        put(static_cast<std::uint64_t>(v.size()));
        buf_ += v;
    }
    const std::string& bytes() const { return buf_; }

private:
    std::string buf_;
};

class ByteReader {
public:
    ByteReader(std::string file, const char* p, std::size_t n) : file_(std::move(file)), p_(p), n_(n) {}
    template <class T>
    T get() {
        static_assert(std::is_trivially_copyable_v<T>);
        need(sizeof(T));
        T v;
        std::memcpy(&v, p_ + at_, sizeof(T));
        at_ += sizeof(T);
        return v;
    }
    /// A vector that must hold `expected` values.
    std::vector<double> vec(std::size_t expected, const char* what) {
        const auto n = get<std::uint64_t>();
        if (n != expected)
            throw InputError(file_, what, "holds " + std::to_string(n) + " values where the checkpoint expects " +
                                              std::to_string(expected) + " (corrupt checkpoint)");
        return payload(n);
    }
    /// A vector of any length the bytes hold.
    std::vector<double> vec(const char* what) {
        const auto n = get<std::uint64_t>();
        if (n > (n_ - at_) / sizeof(double))
            throw InputError(file_, what, "ends early inside its payload (corrupt checkpoint)");
        return payload(n);
    }
    std::string str(const char* what) {
        const auto n = get<std::uint64_t>();
        if (n > n_ - at_) throw InputError(file_, what, "ends early inside its payload (corrupt checkpoint)");
        std::string v(p_ + at_, n);
        at_ += n;
        return v;
    }
    bool done() const { return at_ == n_; }
    const std::string& file() const { return file_; }

private:
    std::vector<double> payload(std::uint64_t n) {
        need(n * sizeof(double));
        std::vector<double> v(n);
        if (n > 0) std::memcpy(v.data(), p_ + at_, n * sizeof(double));
        at_ += n * sizeof(double);
        return v;
    }
    void need(std::size_t k) const {
        if (k > n_ - at_) throw InputError(file_, "checkpoint", "ends early inside its payload (corrupt checkpoint)");
    }
    std::string file_;
    const char* p_;
    std::size_t n_, at_ = 0;
};

}  // namespace hev::optim
