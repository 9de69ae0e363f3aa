#pragma once
// Reading CSV files (cycles, bench points, thermal traces): lines, fields and numbers, with the
// spreadsheet dialects (`,` with decimal points, or `;` where a decimal comma may appear).
// Internal to the readers; errors are InputError `FILE: line N, COLUMN: RULE`.
#include <charconv>
#include <cmath>
#include <string>
#include <vector>

#include "hev/errors.hpp"

namespace hev::io::csv {

std::string trim(const std::string& cell);
/// The fields of a line, trimmed; a trailing separator gives a trailing empty field.
std::vector<std::string> split(const std::string& line, char separator);
/// A field as a message quotes it: at most 40 bytes, cut at a character boundary.
std::string clip(const std::string& text);
/// Splits `bytes` into lines (\n, \r\n or a lone \r, as old spreadsheets write).
std::vector<std::string> lines_of(const std::string& bytes);

/// How a CSV writes its fields: `,` with a decimal point, or (spreadsheets in many locales) `;`,
/// where a decimal comma may appear as well.
struct Dialect {
    char separator = ',';
    bool decimal_comma = false;
};
/// The dialect of a file from its header line; a header that mixes `,` and `;` is refused.
Dialect dialect_of(const std::string& header, const std::string& file, const std::string& where);

/// A number from a field; `where()` names the field for a message and is only called for one.
template <class Where>
double parse_number(std::string text, const Dialect& dialect, const std::string& file, const Where& where) {
    if (dialect.decimal_comma && text.find(',') != std::string::npos) {
        // "12,5" is unambiguous; "1.234,5" or "1,2,3" could be a thousands separator or a typo.
        if (text.find('.') != std::string::npos || text.find(',') != text.rfind(','))
            throw InputError(file, where(),
                             "is ambiguous (\"" + clip(text) + "\" mixes decimal and thousands separators); write it as 1234.5");
        text[text.find(',')] = '.';
    }
    double v = 0;
    const auto* end = text.data() + text.size();
    auto [p, ec] = std::from_chars(text.data(), end, v);
    if (text.empty() || ec != std::errc() || p != end) throw InputError(file, where(), "is not a number (\"" + clip(text) + "\")");
    if (!std::isfinite(v)) throw InputError(file, where(), "must be finite (got \"" + clip(text) + "\")");
    return v;
}

}  // namespace hev::io::csv
