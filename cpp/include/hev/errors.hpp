#pragma once
// Errors that cross every interface of hevcpp.
#include <stdexcept>
#include <string>

namespace hev {

/// \brief Bad input data: a file, a field, a rule. The message reads `FILE: FIELD: RULE`.
/// Derives from std::invalid_argument so that it reaches Python as a ValueError.
class InputError : public std::invalid_argument {
public:
    using std::invalid_argument::invalid_argument;
    InputError(const std::string& where, const std::string& field, const std::string& rule)
        : std::invalid_argument(where + ": " + field + ": " + rule) {}
};

}  // namespace hev
