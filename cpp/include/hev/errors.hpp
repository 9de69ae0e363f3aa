#pragma once
// Errors that cross every interface of hevcpp.
#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>

namespace hev {

/// Length of the well-formed UTF-8 sequence that starts at s[i], or 0 when it is not one
/// (overlong forms, surrogates and code points above U+10FFFF are not well-formed).
inline std::size_t utf8_sequence_length(std::string_view s, std::size_t i) {
    const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(s[k]); };
    const unsigned char b = byte(i);
    if (b < 0x80) return 1;
    std::size_t n = 0;
    unsigned char lo = 0x80, hi = 0xBF;  // allowed range of the second byte
    if (b >= 0xC2 && b <= 0xDF) n = 2;
    else if (b == 0xE0) n = 3, lo = 0xA0;
    else if (b >= 0xE1 && b <= 0xEC) n = 3;
    else if (b == 0xED) n = 3, hi = 0x9F;
    else if (b >= 0xEE && b <= 0xEF) n = 3;
    else if (b == 0xF0) n = 4, lo = 0x90;
    else if (b >= 0xF1 && b <= 0xF3) n = 4;
    else if (b == 0xF4) n = 4, hi = 0x8F;
    else return 0;
    if (i + n > s.size()) return 0;
    if (byte(i + 1) < lo || byte(i + 1) > hi) return 0;
    for (std::size_t k = 2; k < n; ++k)
        if (byte(i + k) < 0x80 || byte(i + k) > 0xBF) return 0;
    return n;
}

/// Offset of the first byte of `s` that does not begin a well-formed UTF-8 sequence, or npos.
inline std::size_t first_invalid_utf8(std::string_view s) {
    for (std::size_t i = 0; i < s.size();) {
        const std::size_t n = utf8_sequence_length(s, i);
        if (n == 0) return i;
        i += n;
    }
    return std::string_view::npos;
}

/// `s` with every byte that is not part of well-formed UTF-8 written as \xHH, so that a
/// message quoting a file's bytes or a file name is always valid UTF-8 (Python decodes every
/// exception message as UTF-8 and would otherwise raise UnicodeDecodeError instead).
inline std::string escape_invalid_utf8(std::string_view s) {
    static const char digits[] = "0123456789ABCDEF";
    std::string out;
    out.reserve(s.size());
    for (std::size_t i = 0; i < s.size();) {
        const std::size_t n = utf8_sequence_length(s, i);
        if (n > 0) {
            out.append(s.substr(i, n));
            i += n;
        } else {
            const auto b = static_cast<unsigned char>(s[i++]);
            out += "\\x";
            out += digits[b >> 4];
            out += digits[b & 0xF];
        }
    }
    return out;
}

/// \brief Bad input data: a file, a field, a rule. The message reads `FILE: FIELD: RULE` and is
/// always valid UTF-8 (invalid bytes appear as \xHH). Derives from std::invalid_argument so
/// that it reaches Python as a ValueError.
class InputError : public std::invalid_argument {
public:
    explicit InputError(const std::string& message) : std::invalid_argument(escape_invalid_utf8(message)) {}
    explicit InputError(const char* message) : InputError(std::string(message)) {}
    InputError(const std::string& where, const std::string& field, const std::string& rule)
        : InputError(where + ": " + field + ": " + rule) {}
};

}  // namespace hev
