// A small JSON reader for the host tests (objects, arrays, strings, integers, bools, null).
// It reads test_vectors.json; it is not used on the microcontroller.
#ifndef TOUCHWILD_MINI_JSON_H
#define TOUCHWILD_MINI_JSON_H

#include <cctype>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace mini_json {

struct Value {
    enum Kind { NUL, BOOL, INT, STRING, ARRAY, OBJECT } kind = NUL;
    long long number = 0;
    std::string text;
    std::vector<Value> items;
    std::map<std::string, Value> fields;

    const Value& operator[](const std::string& key) const {
        auto it = fields.find(key);
        if (kind != OBJECT || it == fields.end()) throw std::runtime_error("missing key: " + key);
        return it->second;
    }
};

class Parser {
  public:
    explicit Parser(const std::string& src) : s_(src) {}

    Value parse() {
        Value v = value();
        skip();
        if (i_ != s_.size()) fail("trailing characters");
        return v;
    }

  private:
    const std::string& s_;
    size_t i_ = 0;

    [[noreturn]] void fail(const std::string& what) {
        throw std::runtime_error("json: " + what + " at offset " + std::to_string(i_));
    }
    void skip() { while (i_ < s_.size() && std::isspace((unsigned char)s_[i_])) ++i_; }
    char peek() { skip(); if (i_ >= s_.size()) fail("unexpected end"); return s_[i_]; }
    void expect(char c) { if (peek() != c) fail(std::string("expected ") + c); ++i_; }
    bool literal(const char* word) {
        std::string w(word);
        if (s_.compare(i_, w.size(), w) != 0) return false;
        i_ += w.size();
        return true;
    }

    Value value() {
        Value v;
        char c = peek();
        if (c == '{') {
            v.kind = Value::OBJECT;
            ++i_;
            if (peek() == '}') { ++i_; return v; }
            do {
                std::string key = string();
                expect(':');
                v.fields[key] = value();
            } while (peek() == ',' && ++i_);
            expect('}');
        } else if (c == '[') {
            v.kind = Value::ARRAY;
            ++i_;
            if (peek() == ']') { ++i_; return v; }
            do { v.items.push_back(value()); } while (peek() == ',' && ++i_);
            expect(']');
        } else if (c == '"') {
            v.kind = Value::STRING;
            v.text = string();
        } else if (c == '-' || std::isdigit((unsigned char)c)) {
            v.kind = Value::INT;
            size_t used = 0;
            v.number = std::stoll(s_.substr(i_, 24), &used);
            i_ += used;
        } else if (literal("true")) {
            v.kind = Value::BOOL;
            v.number = 1;
        } else if (literal("false")) {
            v.kind = Value::BOOL;
        } else if (literal("null")) {
            v.kind = Value::NUL;
        } else {
            fail("unexpected character");
        }
        return v;
    }

    std::string string() {
        expect('"');
        std::string out;
        while (i_ < s_.size() && s_[i_] != '"') {
            if (s_[i_] == '\\') fail("escapes are not used in the test vectors");
            out += s_[i_++];
        }
        expect('"');
        return out;
    }
};

}  // namespace mini_json

#endif  // TOUCHWILD_MINI_JSON_H
