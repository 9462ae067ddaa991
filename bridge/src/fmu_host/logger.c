/* The FMI 2.0 logger callback is variadic (fmi2CallbackLogger). Stable Rust cannot define a
 * variadic function, so this shim formats the message with vsnprintf and hands the finished
 * text to the Rust side (fmu_host::log). */
#include <stdarg.h>
#include <stdio.h>

void crane_host_log(void *env, const char *instance, int status, const char *category,
                    const char *message);

void crane_host_logger(void *env, const char *instance, int status, const char *category,
                       const char *format, ...) {
    char text[8192];
    va_list args;
    va_start(args, format);
    if (format) {
        vsnprintf(text, sizeof text, format, args);
    } else {
        text[0] = '\0';
    }
    va_end(args);
    crane_host_log(env, instance, status, category, text);
}
