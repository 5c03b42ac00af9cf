# SPDX-License-Identifier: Apache-2.0
# The install layout (`cmake --install build [--prefix P]`; docs/deploy.md):
#   P/bin/                          the programs
#   CONF/diverlinkd.textproto,      the server's and the pilot's config, the
#   CONF/pilot.textproto, grammar/, the grammars and the marker card deck
#   markers/                        (CONF: /etc/diverlink for
#                                   P=/usr, else P/etc/diverlink)
#   P/share/diverlink/models/       the shipped models (also built in)
#   P/share/diverlink/scenarios/    the sim's episodes
#   P/share/doc/diverlink/          the docs
#   P/lib/systemd/system/           diverlinkd.service, diverlink-pilot.service
#   P/lib/sysusers.d/diverlink.conf the services' user
# Paths are worked out when installing, so that --prefix gives units that
# name the binaries and configs where they were put. A config already in
# CONF is kept: an upgrade must not undo the operator's edits.
install(CODE "
  set(prefix \"\${CMAKE_INSTALL_PREFIX}\")
  if(prefix STREQUAL \"/usr\")
    set(CONF_DIR /etc/diverlink)
  else()
    set(CONF_DIR \"\${prefix}/etc/diverlink\")
  endif()
  set(BIN_DIR \"\${prefix}/bin\")
  set(DOC_DIR \"\${prefix}/share/doc/diverlink\")
  foreach(config diverlinkd.textproto pilot.textproto)
    if(EXISTS \"\$ENV{DESTDIR}\${CONF_DIR}/\${config}\")
      message(STATUS \"Keeping: \$ENV{DESTDIR}\${CONF_DIR}/\${config}\")
    else()
      file(INSTALL \"${PROJECT_SOURCE_DIR}/config/\${config}\"
           DESTINATION \"\$ENV{DESTDIR}\${CONF_DIR}\")
    endif()
  endforeach()
  file(INSTALL \"${PROJECT_SOURCE_DIR}/config/grammar\" \"${PROJECT_SOURCE_DIR}/config/markers\"
       DESTINATION \"\$ENV{DESTDIR}\${CONF_DIR}\")
  foreach(unit diverlinkd diverlink-pilot)
    configure_file(\"${CMAKE_CURRENT_SOURCE_DIR}/systemd/\${unit}.service.in\"
                   \"${CMAKE_CURRENT_BINARY_DIR}/\${unit}.service\" @ONLY)
    file(INSTALL \"${CMAKE_CURRENT_BINARY_DIR}/\${unit}.service\"
         DESTINATION \"\$ENV{DESTDIR}\${prefix}/lib/systemd/system\")
  endforeach()
")
install(FILES systemd/diverlink.sysusers DESTINATION lib/sysusers.d RENAME diverlink.conf)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/ DESTINATION share/diverlink/models
        PATTERN "weights.pt" EXCLUDE)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/config/scenarios/ DESTINATION share/diverlink/scenarios)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/ DESTINATION share/doc/diverlink)
install(FILES ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/LICENSE
        DESTINATION share/doc/diverlink)
