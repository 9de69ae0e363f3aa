#include "csv_reader.hpp"

namespace hev::io::csv {

std::string trim(const std::string& cell) {
    const auto b = cell.find_first_not_of(" \t\r");
    const auto e = cell.find_last_not_of(" \t\r");
    return b == std::string::npos ? "" : cell.substr(b, e - b + 1);
}

std::vector<std::string> split(const std::string& line, char separator) {
    std::vector<std::string> out;
    std::size_t from = 0;
    for (std::size_t at = line.find(separator); at != std::string::npos; at = line.find(separator, from)) {
        out.push_back(trim(line.substr(from, at - from)));
        from = at + 1;
    }
    if (from < line.size()) out.push_back(trim(line.substr(from)));
    if (!line.empty() && line.back() == separator) out.emplace_back();  // a trailing empty field
    return out;
}

std::string clip(const std::string& text) {
    if (text.size() <= 40) return text;
    std::size_t cut = 40;
    while (cut > 0 && (static_cast<unsigned char>(text[cut]) & 0xC0) == 0x80) --cut;
    return text.substr(0, cut) + "...";
}

std::vector<std::string> lines_of(const std::string& bytes) {
    std::vector<std::string> out;
    std::string line;
    for (std::size_t i = 0; i < bytes.size(); ++i) {
        const char c = bytes[i];
        if (c == '\n' || c == '\r') {
            out.push_back(line);
            line.clear();
            if (c == '\r' && i + 1 < bytes.size() && bytes[i + 1] == '\n') ++i;
        } else {
            line += c;
        }
    }
    if (!line.empty()) out.push_back(line);
    return out;
}

Dialect dialect_of(const std::string& header, const std::string& file, const std::string& where) {
    if (header.find(';') == std::string::npos) return {};
    if (header.find(',') != std::string::npos) throw InputError(file, where, "mixes , and ; as separators");
    return {';', true};
}

}  // namespace hev::io::csv
