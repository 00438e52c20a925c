add_executable(dem main.cpp)
target_link_libraries(dem PRIVATE dem_engine CLI11::CLI11 tomlplusplus::tomlplusplus dem_warnings)
